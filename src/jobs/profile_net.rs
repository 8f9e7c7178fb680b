//! `scage profile delta-net`: Δ-Net inference chunks/s and training steps/s
//! per preset and Burn backend, side by side in one run, with each backend's
//! output checked against flex (the CPU reference) on the same input and weights.

use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use serde::Serialize;

use crate::anomaly::backend::{ModelDevice, NnBackend, choose_device};
use crate::anomaly::delta_net::{DeltaNet, DeltaNetConfig, GeometryTensors, Preset};
use crate::anomaly::geometry::{build_geometry, grid_coords};
use crate::anomaly::serialize::Order;
use crate::anomaly::weights::copy_to_device;
use crate::error::Result;
use crate::gpu::GpuContext;
use crate::train::batch_loss;
use crate::train::data::{DataConfig, Sample, TrainingData};

/// One preset on one backend.
#[derive(Debug, Serialize)]
pub struct NetProfileRow {
    pub preset: String,
    pub backend: String,
    pub device: String,
    pub parameters: usize,
    pub chunk_points: usize,
    pub batch: usize,
    /// Inference (forward + readback), chunks per second.
    pub infer_chunks_per_s: f64,
    /// Training steps (forward, Chamfer, backward, AdamW) per second at `batch`.
    pub train_steps_per_s: Option<f64>,
    /// Largest |Δ_backend − Δ_flex| over the batch, metres (same weights, same input).
    pub max_abs_diff_vs_flex_m: f64,
    /// Largest |Δ_flex|, metres, for scale.
    pub max_abs_delta_m: f64,
}

/// The whole profile.
#[derive(Debug, Serialize)]
pub struct NetProfile {
    pub rows: Vec<NetProfileRow>,
    /// Inference chunks/s of each backend divided by flex's, per preset.
    pub infer_ratio_vs_flex: Vec<(String, String, f64)>,
}

/// Δ (flattened xyz, metres) for each sample's corrupted input, in sample order.
pub fn delta_for_samples(
    model: &DeltaNet,
    cfg: &DeltaNetConfig,
    samples: &[Sample],
    device: &Device,
) -> Vec<f32> {
    let grids: Vec<_> = samples
        .iter()
        .map(|s| grid_coords(&s.input, cfg.grid_size_m))
        .collect();
    let geo = build_geometry(&grids, cfg.levels(), cfg.patch_size, &Order::ALL);
    let tensors = GeometryTensors::new(&geo, device);
    let x = crate::train::samples_input(cfg, samples, device);
    model
        .forward(x, &tensors)
        .to_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32")
}

/// Profiles `presets` × `backends`. The weights are the preset's seeded
/// initialisation with a non-zero head (the shipped head starts at zero), so
/// outputs are comparable across backends.
pub fn profile_delta_net(
    ctx: Option<&GpuContext>,
    presets: &[Preset],
    backends: &[NnBackend],
    chunk_points: usize,
    batch: usize,
    repeats: usize,
    train: bool,
) -> Result<NetProfile> {
    let data = TrainingData::procedural(
        1,
        DataConfig {
            chunk_points,
            ..Default::default()
        },
    )?;
    let samples: Vec<Sample> = (0..batch as u64).map(|i| data.sample(0, i)).collect();
    let devices: Vec<ModelDevice> = backends
        .iter()
        .map(|b| choose_device(ctx, *b))
        .collect::<Result<_>>()?;
    let mut rows = Vec::new();
    for &preset in presets {
        let cfg = DeltaNetConfig::preset(preset);
        let flex = Device::flex();
        let mut reference = cfg.init_seeded(1, &flex);
        let hidden = reference.head_out.weight.dims()[0];
        reference.head_out = burn::nn::LinearConfig::new(hidden, 3).init(&flex);
        let expected = delta_for_samples(&reference, &cfg, &samples, &flex);
        let max_abs_delta = expected.iter().fold(0f32, |m, v| m.max(v.abs())) as f64;
        for md in &devices {
            let model = copy_to_device(&reference, &cfg, &md.device)?;
            let got = delta_for_samples(&model, &cfg, &samples, &md.device); // warm-up (kernel compilation)
            let diff = got
                .iter()
                .zip(&expected)
                .fold(0f32, |m, (a, b)| m.max((a - b).abs())) as f64;
            let t = Instant::now();
            for _ in 0..repeats {
                delta_for_samples(&model, &cfg, &samples, &md.device);
            }
            let infer = (repeats * batch) as f64 / t.elapsed().as_secs_f64();
            let train_rate = if train {
                let ad = md.device.clone().autodiff();
                let mut m = copy_to_device(&reference, &cfg, &ad)?;
                let mut optim = AdamWConfig::new().init();
                let mut step = |m: DeltaNet| {
                    let loss = batch_loss(&m, &cfg, &samples, 0, &ad);
                    let grads = GradientsParams::from_grads(loss.backward(), &m);
                    optim.step(1e-4, m, grads)
                };
                m = step(m); // warm-up
                let t = Instant::now();
                for _ in 0..repeats {
                    m = step(m);
                }
                Some(repeats as f64 / t.elapsed().as_secs_f64())
            } else {
                None
            };
            rows.push(NetProfileRow {
                preset: format!("{preset:?}").to_lowercase(),
                backend: format!("{:?}", md.backend).to_lowercase(),
                device: md.description.clone(),
                parameters: reference.num_params(),
                chunk_points,
                batch,
                infer_chunks_per_s: infer,
                train_steps_per_s: train_rate,
                max_abs_diff_vs_flex_m: diff,
                max_abs_delta_m: max_abs_delta,
            });
        }
    }
    let mut infer_ratio_vs_flex = Vec::new();
    for r in &rows {
        if let Some(f) = rows
            .iter()
            .find(|f| f.preset == r.preset && f.backend == "flex")
        {
            infer_ratio_vs_flex.push((
                r.preset.clone(),
                r.backend.clone(),
                r.infer_chunks_per_s / f.infer_chunks_per_s,
            ));
        }
    }
    Ok(NetProfile {
        rows,
        infer_ratio_vs_flex,
    })
}
