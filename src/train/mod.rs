//! `scage train`: Δ-Net training with AdamW, warmup + cosine learning-rate
//! schedule, bidirectional Chamfer loss, checkpoints every K steps and
//! `--resume`, a loss-curve PNG and a metrics JSON. Deterministic for a seed
//! on one backend: the data stream is a pure function of (seed, sample index),
//! the model initialisation of the seed. (One training at a time per process:
//! concurrent trainings in one process share Burn's thread pool and autodiff
//! state and can diverge in the last bits.)

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use glam::Vec3;

pub mod average;
pub mod calibrate;
pub mod data;
pub mod observed;

use crate::anomaly::backend::ModelDevice;
use crate::anomaly::chamfer::chamfer_loss;
use crate::anomaly::delta_net::{
    DeltaNet, DeltaNetConfig, GeometryTensors, input_tensor, shuffled_orders,
};
use crate::anomaly::geometry::{build_geometry, grid_coords};
use crate::anomaly::weights::{self, ModelMeta};
use crate::error::{Error, Result};
use data::{DataConfig, Sample, TrainingData};
use observed::{ObservationRecipe, ObservedData};

/// Training settings.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    pub model: DeltaNetConfig,
    pub data: DataConfig,
    /// Procedural training scenes (seeds from 1 000 000).
    pub scenes: usize,
    /// Extra mesh folders to train on.
    pub mesh_dirs: Vec<PathBuf>,
    pub steps: u64,
    /// Chunks per step.
    pub batch: usize,
    pub learning_rate: f64,
    pub warmup_steps: u64,
    pub weight_decay: f32,
    pub seed: u64,
    pub checkpoint_every: u64,
    /// Also keep the weights every K steps as `snapshots/step_NNNNNN.bpk`
    /// (loadable with `--weights`), for choosing the number of steps by
    /// validation results; `None`: none kept.
    #[serde(default)]
    pub snapshot_every: Option<u64>,
    /// Ship the parameter-wise mean of the last K snapshots (the one at
    /// `steps` and the K − 1 before it, [`average`]) as `delta_net.bpk`
    /// instead of the final weights; needs `snapshot_every` dividing
    /// `steps`. `None`: the final weights.
    #[serde(default)]
    pub average_snapshots: Option<u64>,
    /// The command line, recorded in the weights' sidecar.
    pub recipe: String,
    /// Where training pairs come from.
    #[serde(default)]
    pub source: TrainingSource,
    /// Partial maps for [`TrainingSource::Observed`] and `Mixed`.
    #[serde(default)]
    pub observation: ObservationRecipe,
    /// Folder caching the partial maps (`None`: not cached).
    #[serde(default)]
    pub observation_cache: Option<PathBuf>,
}

/// Where training pairs come from.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum TrainingSource {
    /// Complete surface chunks with synthetic corruptions (noise, scaling,
    /// shear, masking: [`DataConfig::corruption`]); the paper's recipe, that of
    /// `assets/delta_net_tiny.bpk`.
    #[default]
    Corrupted,
    /// Chunks of partial maps made by the sensor and map pipeline, against
    /// the complete surface of the same region ([`observed`]).
    Observed,
    /// Even sample indices corrupted, odd ones observed.
    Mixed,
}

/// Progress written to `state.json` with every checkpoint.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct TrainState {
    pub step: u64,
    /// Loss of every step so far.
    pub losses: Vec<f32>,
    pub seconds: f64,
}

/// Summary written to `metrics.json`.
#[derive(Debug, serde::Serialize)]
pub struct TrainReport {
    pub steps: u64,
    pub first_loss: f32,
    pub final_loss: f32,
    pub seconds: f64,
    pub steps_per_s: f64,
    pub chunks_per_s: f64,
    pub parameters: usize,
    pub device: String,
    pub out_dir: PathBuf,
}

/// Learning rate at `step`: linear warmup, then cosine decay to 5 % of the peak.
pub fn learning_rate(cfg: &TrainConfig, step: u64) -> f64 {
    if step < cfg.warmup_steps {
        return cfg.learning_rate * (step + 1) as f64 / cfg.warmup_steps as f64;
    }
    let t = (step - cfg.warmup_steps) as f64
        / (cfg.steps.saturating_sub(cfg.warmup_steps)).max(1) as f64;
    cfg.learning_rate * (0.05 + 0.95 * 0.5 * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos()))
}

fn tensor_of(points: &[Vec3], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
    Tensor::<2>::from_data(TensorData::new(flat, [points.len(), 3]), device)
}

/// The network input of `samples`' inputs, in order ([`input_tensor`]).
pub fn samples_input(cfg: &DeltaNetConfig, samples: &[Sample], device: &Device) -> Tensor<2> {
    input_tensor(
        cfg,
        samples
            .iter()
            .map(|s| (s.input.as_slice(), s.view_dirs.as_slice())),
        device,
    )
}

/// The mean loss of one batch: Chamfer to each sample's target, or the
/// mean squared error to its per-point target shift where it has one.
pub fn batch_loss(
    model: &DeltaNet,
    cfg: &DeltaNetConfig,
    samples: &[Sample],
    step_seed: u64,
    device: &Device,
) -> Tensor<1> {
    let grids: Vec<_> = samples
        .iter()
        .map(|s| grid_coords(&s.input, cfg.grid_size_m))
        .collect();
    let geo = build_geometry(
        &grids,
        cfg.levels(),
        cfg.patch_size,
        &shuffled_orders(step_seed),
    );
    let tensors = GeometryTensors::new(&geo, device);
    let x = samples_input(cfg, samples, device);
    let positions = x.clone().narrow(1, 0, 3);
    let pred = positions.clone() + model.forward(x, &tensors); // pred = noisy + Δ
    let mut start = 0;
    let mut total: Option<Tensor<1>> = None;
    for s in samples {
        let n = s.input.len();
        let p = pred.clone().narrow(0, start, n);
        let l = match &s.target_shift {
            // Mean over points of |Δ − Δ*|², m² (weighted when the sample
            // has point weights).
            Some(shift) => {
                let target = positions.clone().narrow(0, start, n) + tensor_of(shift, device);
                let squared = (p - target).powf_scalar(2.0).sum_dim(1);
                if s.point_weights.is_empty() {
                    squared.mean()
                } else {
                    let total: f32 = s.point_weights.iter().sum();
                    let w = Tensor::<2>::from_data(
                        TensorData::new(s.point_weights.clone(), [n, 1]),
                        device,
                    );
                    (squared * w).sum().div_scalar(total)
                }
            }
            None => chamfer_loss(p, tensor_of(&s.target, device)),
        };
        total = Some(match total {
            None => l,
            Some(t) => t + l,
        });
        start += n;
    }
    total
        .expect("non-empty batch")
        .div_scalar(samples.len() as f32)
}

/// Where [`TrainConfig::snapshot_every`] keeps the weights after `step` steps.
pub fn snapshot_path(out_dir: &Path, step: u64) -> PathBuf {
    out_dir
        .join("snapshots")
        .join(format!("step_{step:06}.bpk"))
}

fn checkpoint_paths(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    (
        dir.join("checkpoint.bpk"),
        dir.join("optimizer.bpk"),
        dir.join("state.json"),
    )
}

/// Trains (or resumes) into `out_dir`: `checkpoint.bpk` + `.json` (latest
/// weights), `optimizer.bpk`, `state.json`, `loss.png`, `metrics.json`, and at
/// the end `delta_net.bpk` + `delta_net.json`. `episodes` runs the
/// frontier episodes of [`observed::MapTrajectory::Frontier`] (`None`
/// otherwise is fine).
pub fn train(
    cfg: &TrainConfig,
    out_dir: &Path,
    resume: bool,
    md: &ModelDevice,
    episodes: Option<&crate::gpu::GpuContext>,
) -> Result<TrainReport> {
    cfg.model.validate()?;
    cfg.data.corruption.validate()?;
    if cfg.model.view_dir_input && cfg.source != TrainingSource::Observed {
        return Err(Error::invalid(
            "--view-dir-input",
            "needs --data observed: corrupted complete surface has no sensor to point at",
        ));
    }
    if cfg.observation.depth_weighted_loss
        && (cfg.source != TrainingSource::Observed || !cfg.observation.target.is_shift())
    {
        return Err(Error::invalid(
            "--depth-weighted-loss",
            "needs --data observed --target shift or unseen-share: it weighs a shift target's per-point error",
        ));
    }
    if cfg.batch == 0
        || cfg.steps == 0
        || cfg.checkpoint_every == 0
        || cfg.snapshot_every == Some(0)
    {
        return Err(Error::invalid(
            "train",
            "steps, batch, checkpoint and snapshot intervals must be positive",
        ));
    }
    let averaged_steps = averaged_steps(cfg)?;
    let device = md.device.clone().autodiff();
    let (ck_model, ck_optim, ck_state) = checkpoint_paths(out_dir);
    let corrupted = if cfg.source == TrainingSource::Observed {
        None
    } else {
        let mut data = TrainingData::procedural(cfg.scenes, cfg.data)?;
        for dir in &cfg.mesh_dirs {
            data.add_folder(dir, &Default::default())?;
        }
        Some(data)
    };
    let observed = if cfg.source == TrainingSource::Corrupted {
        None
    } else {
        let mut data = ObservedData::procedural(
            cfg.scenes,
            cfg.observation,
            crate::anomaly::chunks::ScoreConfig {
                chunk_points: cfg.data.chunk_points,
                ..Default::default()
            },
            cfg.data.voxel_m,
            cfg.observation_cache.as_deref(),
            episodes,
        )?;
        for dir in &cfg.mesh_dirs {
            data.add_folder(dir, cfg.observation_cache.as_deref(), episodes)?;
        }
        Some(data)
    };
    if corrupted.as_ref().is_some_and(|d| d.clouds.is_empty())
        || observed.as_ref().is_some_and(|d| d.clouds.is_empty())
    {
        return Err(Error::invalid(
            "train",
            "no training scenes (use --scenes or --meshes)",
        ));
    }
    let sample = |index: u64| -> Result<Sample> {
        match (&corrupted, &observed) {
            (Some(c), Some(_)) if index.is_multiple_of(2) => Ok(c.sample(cfg.seed, index)),
            (_, Some(o)) => o.sample(cfg.seed, index),
            (Some(c), None) => Ok(c.sample(cfg.seed, index)),
            (None, None) => unreachable!("one source is always built"),
        }
    };

    let mut model = cfg.model.init_seeded(cfg.seed, &device);
    let mut optim = AdamWConfig::new()
        .with_weight_decay(cfg.weight_decay)
        .init();
    let mut state = TrainState::default();
    if resume && ck_state.exists() {
        let text = std::fs::read_to_string(&ck_state).map_err(|e| Error::io(&ck_state, e))?;
        state = serde_json::from_str(&text)
            .map_err(|e| Error::decode(ck_state.display(), "training state", e))?;
        model = weights::load(&ck_model, &device)?.0;
        optim = optim
            .load(&ck_optim)
            .map_err(|e| Error::decode(ck_optim.display(), "optimizer state", e))?;
        eprintln!(
            "scage: resuming at step {} from {}",
            state.step,
            out_dir.display()
        );
    }

    let parameters = model.num_params();
    let bar = crate::progress::progress(cfg.steps, "training");
    bar.set_position(state.step);
    let t0 = Instant::now();
    let start_step = state.step;
    let seconds_before = state.seconds;
    while state.step < cfg.steps {
        let step = state.step;
        let samples: Vec<Sample> = (0..cfg.batch as u64)
            .map(|b| sample(step * cfg.batch as u64 + b))
            .collect::<Result<_>>()?;
        let loss = batch_loss(&model, &cfg.model, &samples, cfg.seed ^ step, &device);
        let value: f32 = loss.clone().into_scalar::<f32>();
        if !value.is_finite() {
            return Err(Error::invalid(
                "train",
                format!("loss became {value} at step {step}; lower --lr"),
            ));
        }
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(learning_rate(cfg, step), model, grads);
        state.losses.push(value);
        state.step += 1;
        bar.set_message(format!("loss {value:.5}"));
        bar.inc(1);
        if cfg.snapshot_every.is_some_and(|k| state.step % k == 0) {
            weights::save(
                &model,
                &meta_for(cfg, &state, recent_loss(&state)),
                &snapshot_path(out_dir, state.step),
            )?;
        }
        if state.step % cfg.checkpoint_every == 0 || state.step == cfg.steps {
            state.seconds = seconds_before + t0.elapsed().as_secs_f64();
            write_checkpoint(
                cfg,
                out_dir,
                &model,
                &optim,
                &state,
                &md.description,
                parameters,
            )?;
            crate::progress::log_if_hidden(&bar, || {
                let recent = &state.losses[state.losses.len().saturating_sub(100)..];
                let mean = recent.iter().sum::<f32>() / recent.len().max(1) as f32;
                let per_step = t0.elapsed().as_secs_f64() / (state.step - start_step).max(1) as f64;
                format!(
                    "training step {}/{}, mean loss of the last {} steps {mean:.5}, {:.2} steps/s, {:.0} s left; checkpoint written",
                    state.step,
                    cfg.steps,
                    recent.len(),
                    1.0 / per_step,
                    per_step * (cfg.steps - state.step) as f64
                )
            });
        }
    }
    bar.finish_and_clear();
    let elapsed = t0.elapsed().as_secs_f64();
    let done = (state.step - start_step).max(1) as f64;
    let final_loss = recent_loss(&state);
    let mut meta = meta_for(cfg, &state, final_loss);
    // The shipped weights on the plain (non-autodiff) device, where the
    // calibrated score's scale is measured.
    let inference = if averaged_steps.is_empty() {
        weights::copy_to_device(&model, &cfg.model, &md.device)?
    } else {
        let snapshots = averaged_steps
            .iter()
            .map(|&s| Ok(weights::load(&snapshot_path(out_dir, s), &md.device)?.0))
            .collect::<Result<Vec<_>>>()?;
        meta.averaged_steps = averaged_steps;
        average::average(&snapshots)?
    };
    meta.complete_q99_m = Some(calibrate::complete_q99(
        &inference,
        &meta,
        md,
        CALIBRATION_SCENES,
    )?);
    let shipped = if meta.averaged_steps.is_empty() {
        &model
    } else {
        &inference
    };
    weights::save(shipped, &meta, &out_dir.join("delta_net.bpk"))?;
    let report = TrainReport {
        steps: state.step,
        first_loss: state.losses.first().copied().unwrap_or(f32::NAN),
        final_loss,
        seconds: elapsed,
        steps_per_s: done / elapsed,
        chunks_per_s: done * cfg.batch as f64 / elapsed,
        parameters,
        device: md.description.clone(),
        out_dir: out_dir.to_path_buf(),
    };
    crate::export::write_atomic(
        &out_dir.join("metrics.json"),
        &serde_json::to_vec_pretty(&report).expect("serialisable"),
    )?;
    Ok(report)
}

/// Complete training apartments the calibrated score's scale is measured on.
pub const CALIBRATION_SCENES: usize = 4;

/// Mean loss of the last 50 steps: the `final_loss` a weights sidecar
/// records (the checkpoint's, a snapshot's and the final file's).
fn recent_loss(state: &TrainState) -> f32 {
    let tail = &state.losses[state.losses.len().saturating_sub(50)..];
    tail.iter().sum::<f32>() / tail.len().max(1) as f32
}

/// The snapshot steps [`TrainConfig::average_snapshots`] averages, oldest
/// first (empty: none), or why the settings cannot give them.
fn averaged_steps(cfg: &TrainConfig) -> Result<Vec<u64>> {
    let Some(k) = cfg.average_snapshots else {
        return Ok(vec![]);
    };
    let flag = "--average-snapshots";
    let every = match cfg.snapshot_every {
        Some(e) if cfg.steps.is_multiple_of(e) => e,
        _ => {
            return Err(Error::invalid(
                flag,
                "needs --snapshot-every K with K dividing --steps (the last snapshot is the final step)",
            ));
        }
    };
    if k == 0 || k > cfg.steps / every {
        return Err(Error::invalid(
            flag,
            format!(
                "expected 1 to {} (the snapshots that --steps {} and --snapshot-every {every} keep), got {k}",
                cfg.steps / every,
                cfg.steps
            ),
        ));
    }
    Ok((0..k).rev().map(|j| cfg.steps - j * every).collect())
}

fn meta_for(cfg: &TrainConfig, state: &TrainState, final_loss: f32) -> ModelMeta {
    ModelMeta {
        model: cfg.model.clone(),
        data: cfg.data,
        steps: state.step,
        recipe: cfg.recipe.clone(),
        final_loss,
        complete_q99_m: None,
        averaged_steps: vec![],
    }
}

fn write_checkpoint(
    cfg: &TrainConfig,
    out_dir: &Path,
    model: &DeltaNet,
    optim: &burn::optim::ModuleOptimizer,
    state: &TrainState,
    device: &str,
    parameters: usize,
) -> Result<()> {
    let (ck_model, ck_optim, ck_state) = checkpoint_paths(out_dir);
    let recent = recent_loss(state);
    weights::save(model, &meta_for(cfg, state, recent), &ck_model)?;
    let tmp = ck_optim.with_extension("bpk.tmp");
    optim
        .save(&tmp)
        .map_err(|e| Error::decode(ck_optim.display(), "saving optimizer state", e))?;
    std::fs::rename(&tmp, &ck_optim).map_err(|e| Error::io(&ck_optim, e))?;
    crate::export::write_atomic(&ck_state, &serde_json::to_vec(state).expect("serialisable"))?;
    write_loss_png(&out_dir.join("loss.png"), &state.losses, loss_name(cfg))?;
    let metrics = serde_json::json!({
        "step": state.step, "recent_loss": recent, "device": device, "parameters": parameters,
        "config": cfg,
    });
    crate::export::write_atomic(
        &out_dir.join("metrics.json"),
        &serde_json::to_vec_pretty(&metrics).expect("json"),
    )
}

/// What the loss of `cfg` is, for the loss curve's title.
fn loss_name(cfg: &TrainConfig) -> &'static str {
    let shift = cfg.observation.target.is_shift();
    match (cfg.source, shift) {
        (TrainingSource::Corrupted, _) | (_, false) => "bidirectional Chamfer, m²",
        (TrainingSource::Observed, true) => "mean squared error of Δ, m²",
        (TrainingSource::Mixed, true) => "Chamfer / mean squared error of Δ, m²",
    }
}

/// A 760×420 loss curve (log scale, per step and smoothed), white background.
pub fn write_loss_png(path: &Path, losses: &[f32], loss_name: &str) -> Result<()> {
    use crate::export::plot::{Panel, Series, write_panels_png};
    let vals: Vec<(f64, f64)> = losses
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite() && **v > 0.0)
        .map(|(i, v)| ((i + 1) as f64, *v as f64))
        .collect();
    // Trailing mean over ~5 % of the run: per-step losses vary by chunk.
    let window = (vals.len() / 20).max(10);
    let smooth: Vec<(f64, f64)> = (0..vals.len())
        .map(|i| {
            let a = i.saturating_sub(window - 1);
            let mean = vals[a..=i].iter().map(|v| v.1).sum::<f64>() / (i - a + 1) as f64;
            (vals[i].0, mean)
        })
        .collect();
    let (lo, hi) = vals
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v.1), b.max(v.1))
        });
    let (lo, hi) = if lo.is_finite() {
        (lo, hi.max(lo * 1.01))
    } else {
        (1e-3, 1.0)
    };
    let panel = Panel {
        title: format!("training loss ({loss_name})"),
        x_label: "step".into(),
        y_label: "loss".into(),
        x_range: (1.0, vals.len().max(2) as f64),
        y_range: (lo, hi),
        y_log: true,
        series: vec![
            Series {
                label: "per step".into(),
                color: [190, 190, 230],
                line: vals,
                ..Default::default()
            },
            Series {
                label: format!("mean of the last {window} steps"),
                color: [20, 40, 160],
                line: smooth,
                ..Default::default()
            },
        ],
    };
    write_panels_png(path, &[panel], 1, (760, 420))
}
