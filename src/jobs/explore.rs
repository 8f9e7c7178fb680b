//! `scage explore`: one episode of a policy, with its outputs:
//! `metrics.json`, `steps.csv`, `topdown.png` (map + trajectory coloured by
//! time), `reconstruction.ply` (P̃), `map.bt`, and with `--dump-anomalies`
//! the scored P̃ of every SCAGE iteration.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::anomaly::backend::ModelDevice;
use crate::anomaly::chunks::{AnomalyScorer, ScoreConfig};
use crate::anomaly::delta_net::DeltaNet;
use crate::anomaly::weights::ModelMeta;
use crate::error::Result;
use crate::explore::{EpisodeConfig, EpisodeResult, StepRecord};
use crate::export::depth_png::turbo;
use crate::export::write_atomic;
use crate::gpu::GpuContext;
use crate::map::CpuVoxelMap;
use crate::map::export::{indoor_band, top_down_rgb, upscale_rgb};
use crate::plan::utility::UtilityKind;
use crate::policy::frontier::{FrontierConfig, FrontierPolicy};
use crate::policy::nbvp::{NbvpConfig, NbvpPolicy};
use crate::policy::scage::{ScageConfig, ScagePolicy};
use crate::policy::{Policy, PolicyKind};
use crate::scene::Scene;
use crate::scene::mesh::Aabb;

/// A policy and its options, as the CLI and the bench name them.
#[derive(Clone, Debug)]
pub struct PolicySpec {
    pub kind: PolicyKind,
    pub utility: UtilityKind,
    pub lookahead: Option<f64>,
    /// Noisy depth (the paper's starred rows, e.g. `scage*`).
    pub noisy: bool,
}

/// Discount of the second target when a bench names `scage+lookahead`.
pub const DEFAULT_LOOKAHEAD_GAMMA: f64 = 0.5;

impl PolicySpec {
    pub fn new(kind: PolicyKind) -> Self {
        Self {
            kind,
            utility: UtilityKind::GSOverD,
            lookahead: None,
            noisy: false,
        }
    }

    /// Parses a label: `scage`, `frontier`, `nbvp`, `scage[s]`, `scage[s/d]`,
    /// `scage[g/d]`, `scage+lookahead`, each optionally ending in `*` (noisy depth).
    pub fn parse(label: &str) -> crate::Result<Self> {
        let bad = || {
            crate::Error::invalid(
                "--policies",
                format!(
                    "{label:?}; expected scage, frontier, nbvp, scage[s|s/d|g/d], scage+lookahead, optionally with a trailing * for noisy depth"
                ),
            )
        };
        let mut s = label.trim();
        let noisy = s.ends_with('*');
        s = s.trim_end_matches('*');
        let lookahead = s.ends_with("+lookahead");
        s = s.trim_end_matches("+lookahead");
        let (base, utility) = match s.split_once('[') {
            Some((b, u)) => {
                let u = u.strip_suffix(']').ok_or_else(bad)?;
                let kind = [
                    UtilityKind::S,
                    UtilityKind::SOverD,
                    UtilityKind::GOverD,
                    UtilityKind::GSOverD,
                ]
                .into_iter()
                .find(|k| k.label() == u)
                .ok_or_else(bad)?;
                (b, kind)
            }
            None => (s, UtilityKind::GSOverD),
        };
        let kind = PolicyKind::parse(base).ok_or_else(bad)?;
        if kind != PolicyKind::Scage && (lookahead || utility != UtilityKind::GSOverD) {
            return Err(bad());
        }
        Ok(Self {
            kind,
            utility,
            lookahead: lookahead.then_some(DEFAULT_LOOKAHEAD_GAMMA),
            noisy,
        })
    }

    pub fn label(&self) -> String {
        let mut s = self.base_label();
        if self.noisy {
            s.push('*');
        }
        s
    }

    fn base_label(&self) -> String {
        match self.kind {
            PolicyKind::Scage => {
                let mut s = "scage".to_string();
                if self.utility != UtilityKind::GSOverD {
                    s = format!("scage[{}]", self.utility.label());
                }
                if self.lookahead.is_some() {
                    s.push_str("+lookahead");
                }
                s
            }
            k => k.label().to_string(),
        }
    }
}

/// The Δ-Net a SCAGE policy scores with.
pub struct LoadedModel {
    pub model: DeltaNet,
    pub meta: ModelMeta,
    pub device: ModelDevice,
}

/// Builds the policy (SCAGE needs the model).
pub fn make_policy(
    spec: &PolicySpec,
    model: Option<&LoadedModel>,
    dump_dir: Option<PathBuf>,
) -> Result<Box<dyn Policy>> {
    Ok(match spec.kind {
        PolicyKind::Scage => {
            let m = model
                .ok_or_else(|| crate::Error::invalid("--policy scage", "needs Δ-Net weights"))?;
            let scorer = AnomalyScorer::new(
                m.model.clone(),
                m.meta.clone(),
                m.device.clone(),
                ScoreConfig::default(),
            );
            let cfg = ScageConfig {
                utility: spec.utility,
                lookahead: spec.lookahead,
                dump_dir,
                ..Default::default()
            };
            Box::new(ScagePolicy::new(scorer, cfg))
        }
        PolicyKind::Frontier => Box::new(FrontierPolicy::new(FrontierConfig::default())),
        PolicyKind::Nbvp => Box::new(NbvpPolicy::new(NbvpConfig::default())),
    })
}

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
    map: &CpuVoxelMap,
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
    let (result, map) = run_spec(ctx, scene, start, spec, model, &ep_cfg)?;
    write_steps_csv(&out_dir.join("steps.csv"), &result.records)?;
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

/// For callers that only need the numbers.
pub fn episode(
    ctx: &GpuContext,
    scene: &Scene,
    start: usize,
    spec: &PolicySpec,
    model: Option<&LoadedModel>,
    cfg: &EpisodeConfig,
) -> Result<EpisodeResult> {
    run_spec(ctx, scene, start, spec, model, cfg).map(|(result, _)| result)
}

/// One episode of `spec` (noisy depth for `*` labels), with its final map.
fn run_spec(
    ctx: &GpuContext,
    scene: &Scene,
    start: usize,
    spec: &PolicySpec,
    model: Option<&LoadedModel>,
    cfg: &EpisodeConfig,
) -> Result<(EpisodeResult, crate::map::CpuVoxelMap)> {
    let mut cfg = cfg.clone();
    if spec.noisy && cfg.noise.is_none() {
        cfg.noise = Some(crate::sensor::noise::DepthNoise::default());
    }
    let mut policy = make_policy(spec, model, cfg.dump_dir.clone())?;
    let (mut result, map) =
        crate::explore::run_episode_with_map(ctx, scene, start, &cfg, policy.as_mut())?;
    result.policy = spec.label();
    Ok((result, map))
}
