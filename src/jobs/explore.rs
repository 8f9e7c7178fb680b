//! `scage explore`: one episode of a policy, with its outputs:
//! `metrics.json`, `steps.csv`, `topdown.png` (map + trajectory coloured by
//! time), `reconstruction.ply` (P̃), `map.bt`, `map_growth.csv` (each GPU
//! table growth with its load and probe lengths), and with `--dump-anomalies`
//! the scored P̃ of every SCAGE iteration.

use std::path::Path;

use glam::Vec3;

use crate::episode::{EpisodeConfig, EpisodeResult, StepRecord, run_spec_with_map};
use crate::error::Result;
use crate::export::depth_png::turbo;
use crate::export::write_atomic;
use crate::geom::Aabb;
use crate::gpu::GpuContext;
use crate::map::MapView;
use crate::map::export::{indoor_band, top_down_rgb, upscale_rgb};
use crate::map::voxel_map::TableGrowth;
use crate::policy::registry::{LoadedModel, PolicySpec};
use crate::scene::Scene;

/// Writes `steps.csv`: step, coverage, Chamfer (when computed), position, yaw, pitch, path length.
pub fn write_steps_csv(path: &Path, records: &[StepRecord]) -> Result<()> {
    let mut s =
        String::from("step,coverage,chamfer_e3,x_m,y_m,z_m,yaw_rad,pitch_rad,path_length_m\n");
    for r in records {
        s.push_str(&format!(
            "{},{:.6},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3}\n",
            r.step,
            r.coverage,
            r.chamfer_e3.map(|c| format!("{c:.4}")).unwrap_or_default(),
            r.position.x,
            r.position.y,
            r.position.z,
            r.yaw_rad,
            r.pitch_rad,
            r.path_length_m
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// Top-down map with the trajectory drawn over it, coloured by time (blue early, red late).
pub fn write_trajectory_png(
    path: &Path,
    map: &dyn MapView,
    bounds: &Aabb,
    records: &[StepRecord],
) -> Result<()> {
    let scale = 4u32;
    let (w, h, rgb) = top_down_rgb(map, bounds, indoor_band(bounds));
    let (w, h, mut rgb) = upscale_rgb(w, h, &rgb, scale);
    let s = map.voxel_size();
    let lo = (bounds.min / s).floor();
    let hi_y = (bounds.max.y / s).ceil();
    let to_px = |p: Vec3| -> (i64, i64) {
        let x = ((p.x / s - lo.x) * scale as f32) as i64;
        let y = ((hi_y - p.y / s) * scale as f32) as i64;
        (x, y)
    };
    let mut dot = |x: i64, y: i64, c: [u8; 3], r: i64| {
        for dy in -r..=r {
            for dx in -r..=r {
                let (px, py) = (x + dx, y + dy);
                if px >= 0 && py >= 0 && px < w as i64 && py < h as i64 {
                    let i = ((py * w as i64 + px) * 3) as usize;
                    rgb[i..i + 3].copy_from_slice(&c);
                }
            }
        }
    };
    let n = records.len().max(2) as f32;
    for (k, pair) in records.windows(2).enumerate() {
        let c = turbo(k as f32 / (n - 1.0));
        let (a, b) = (to_px(pair[0].position), to_px(pair[1].position));
        let steps = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
        for t in 0..=steps {
            dot(
                a.0 + (b.0 - a.0) * t / steps,
                a.1 + (b.1 - a.1) * t / steps,
                c,
                1,
            );
        }
    }
    if let Some(first) = records.first() {
        let (x, y) = to_px(first.position);
        dot(x, y, [0, 160, 0], 4);
    }
    crate::export::write_rgb_png(path, w, h, &rgb)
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
    let (result, map) = run_spec_with_map(ctx, scene, start, spec, model, &ep_cfg)?;
    write_steps_csv(&out_dir.join("steps.csv"), &result.records)?;
    write_growth_csv(&out_dir.join("map_growth.csv"), &result.growth_log)?;
    write_trajectory_png(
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
