//! `scage explore`: one episode of a policy, with its outputs:
//! `metrics.json`, `steps.csv`, `coverage.png` (coverage and Chamfer vs
//! step), `topdown.png` (map + trajectory coloured by time, legend, scale
//! bar), `episode.gif` (the map growing, with the frustum and the plan),
//! `reconstruction.ply` (P̃), `map.bt`, `map_growth.csv` (each GPU
//! table growth with its load and probe lengths), and with `--dump-anomalies`
//! the scored P̃ of every SCAGE iteration.

use std::path::Path;

use super::topdown::{EpisodeGif, write_topdown_png};
use crate::episode::{EpisodeConfig, EpisodeResult, StepRecord, run_spec};
use crate::error::Result;
use crate::export::write_atomic;
use crate::gpu::GpuContext;
use crate::map::voxel_map::TableGrowth;
use crate::policy::registry::{LoadedModel, PolicySpec};
use crate::scene::Scene;

/// Frames of `episode.gif` over the step budget (about).
const GIF_FRAMES: u32 = 100;

/// Writes `steps.csv`: step, coverage, Chamfer (when computed), position,
/// yaw, pitch, path length, the depth alignment's factor (when aligned).
pub fn write_steps_csv(path: &Path, records: &[StepRecord]) -> Result<()> {
    let mut s = String::from(
        "step,coverage,chamfer_e3,x_m,y_m,z_m,yaw_rad,pitch_rad,path_length_m,depth_scale\n",
    );
    for r in records {
        s.push_str(&format!(
            "{},{:.6},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{}\n",
            r.step,
            r.coverage,
            r.chamfer_e3.map(|c| format!("{c:.4}")).unwrap_or_default(),
            r.position.x,
            r.position.y,
            r.position.z,
            r.yaw_rad,
            r.pitch_rad,
            r.path_length_m,
            r.depth_scale.map(|c| format!("{c:.5}")).unwrap_or_default()
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// Writes `coverage.png`: coverage % vs step above, Chamfer ×10⁻³ (log
/// scale, at the steps where it was computed) below.
pub fn write_coverage_png(path: &Path, result: &EpisodeResult) -> Result<()> {
    use crate::export::plot::{PALETTE, Panel, Series, write_panels_png};
    let steps = result.step_budget.max(result.steps).max(1) as f64;
    let title = format!(
        "{} on {} (start {}, seed {})",
        result.policy, result.scene, result.start, result.seed
    );
    let coverage = Panel {
        title: title.clone(),
        x_label: "step".into(),
        y_label: "coverage %".into(),
        x_range: (1.0, steps),
        y_range: (0.0, 100.0),
        y_log: false,
        series: vec![Series {
            label: format!("coverage (final {:.1} %)", 100.0 * result.coverage),
            color: PALETTE[0],
            line: result
                .coverage_curve
                .iter()
                .enumerate()
                .map(|(i, c)| (i as f64 + 1.0, 100.0 * *c as f64))
                .collect(),
            ..Default::default()
        }],
    };
    let chamfer: Vec<(f64, f64)> = result
        .chamfer_curve
        .iter()
        .filter(|(_, c)| c.is_finite() && *c > 0.0)
        .map(|(s, c)| (*s as f64, *c))
        .collect();
    let (lo, hi) = chamfer
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), (_, c)| {
            (a.min(*c), b.max(*c))
        });
    let chamfer_panel = Panel {
        title: "Chamfer distance of P̃ to the ground-truth surface".into(),
        x_label: "step".into(),
        y_label: "Chamfer ×10⁻³ m² (log)".into(),
        x_range: (1.0, steps),
        y_range: if chamfer.is_empty() {
            (1.0, 10.0)
        } else {
            (lo / 1.5, hi * 1.5)
        },
        y_log: true,
        series: vec![Series {
            label: format!("Chamfer (final {:.2})", result.surface.chamfer_e3),
            color: PALETTE[1],
            line: chamfer,
            markers: true,
            ..Default::default()
        }],
    };
    write_panels_png(path, &[coverage, chamfer_panel], 1, (720, 320))
}

/// Writes one row per table growth: when, which table, why, its slots and
/// used slots then, the entries the CPU mirror held, and its probe lengths.
pub fn write_growth_csv(path: &Path, log: &[TableGrowth]) -> Result<()> {
    let mut s = String::from(
        "frame,table,cause,slots,used,mirrored,load,longest_probe,mean_probe,longest_run\n",
    );
    for g in log {
        s += &format!(
            "{},{},{:?},{},{},{},{:.3},{},{:.2},{}\n",
            g.frame,
            g.table,
            g.cause,
            g.slots,
            g.used,
            g.mirrored,
            g.used as f64 / g.slots as f64,
            g.probes.longest,
            g.probes.mean,
            g.probes.longest_run
        );
    }
    write_atomic(path, s.as_bytes())
}

/// Runs one episode and writes its outputs into `out_dir`.
pub fn explore(
    ctx: &GpuContext,
    scene: &Scene,
    start: usize,
    spec: &PolicySpec,
    model: Option<&LoadedModel>,
    cfg: &EpisodeConfig,
    out_dir: &Path,
) -> Result<EpisodeResult> {
    let mut ep_cfg = cfg.clone();
    if ep_cfg.dump_dir.is_some() {
        ep_cfg.dump_dir = Some(out_dir.join("anomalies"));
    }
    let mut gif = EpisodeGif::new(&out_dir.join("episode.gif"), GIF_FRAMES)?;
    let (result, map) = run_spec(ctx, scene, start, spec, model, &ep_cfg, Some(&mut gif))?;
    gif.finish()?;
    write_steps_csv(&out_dir.join("steps.csv"), &result.records)?;
    write_growth_csv(&out_dir.join("map_growth.csv"), &result.growth_log)?;
    write_coverage_png(&out_dir.join("coverage.png"), &result)?;
    write_topdown_png(
        &out_dir.join("topdown.png"),
        &map,
        &scene.explore_bounds,
        &result.records,
    )?;
    crate::map::export::write_point_store_ply(&out_dir.join("reconstruction.ply"), &map, None)?;
    crate::map::export::write_octomap_bt(&out_dir.join("map.bt"), &map)?;
    write_atomic(
        &out_dir.join("metrics.json"),
        &serde_json::to_vec_pretty(&result).expect("serialisable"),
    )?;
    Ok(result)
}
