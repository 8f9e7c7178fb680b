//! Δ-Net on Burn's wgpu backend (scage's own wgpu device: llvmpipe in CI)
//! against Burn flex, the CPU reference: same weights, same input, same Δ
//! and the same training loss. (Training speed per backend: `scage profile delta-net`.)

mod common;

use burn::prelude::*;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use scage::anomaly::weights::copy_to_device;
use scage::jobs::profile_net::delta_for_samples;
use scage::train::batch_loss;
use scage::train::data::Sample;

/// Two noisy wall corners (metres), as corrupted input and clean target.
fn samples() -> Vec<Sample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    (0..2)
        .map(|k| {
            let target: Vec<Vec3> = (0..300 + 100 * k)
                .map(|i| {
                    let (a, b) = (
                        rng.random_range(-0.5..0.5f32),
                        rng.random_range(-0.5..0.5f32),
                    );
                    if i % 2 == 0 {
                        Vec3::new(a, b, -0.5)
                    } else {
                        Vec3::new(a, -0.5, b)
                    }
                })
                .collect();
            let input = target
                .iter()
                .map(|p| {
                    *p + Vec3::new(
                        rng.random_range(-0.02..0.02),
                        0.0,
                        rng.random_range(-0.02..0.02),
                    )
                })
                .collect();
            Sample {
                input,
                view_dirs: Vec::new(),
                target,
                target_shift: None,
                point_weights: Vec::new(),
            }
        })
        .collect()
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn wgpu_backend_matches_flex_delta_and_loss() {
    let ctx = common::gpu();
    let wgpu = ctx.burn_device();
    let (model, cfg) = common::small_model_on_flex();
    let flex = Device::flex();
    let batch = samples();

    let expected = delta_for_samples(&model, &cfg, &batch, &flex);
    let on_gpu = copy_to_device(&model, &cfg, &wgpu).unwrap();
    let got = delta_for_samples(&on_gpu, &cfg, &batch, &wgpu);
    let scale = expected.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(
        scale > 1e-3,
        "Δ is trivially small ({scale}); the comparison would prove nothing"
    );
    let diff = max_abs_diff(&got, &expected);
    assert!(
        diff <= 1e-4 + 1e-3 * scale,
        "wgpu Δ differs from flex by {diff} m (|Δ| up to {scale} m)"
    );

    // The training loss (Chamfer of noisy + Δ against the clean target) agrees too.
    let loss_flex: f32 = batch_loss(&model, &cfg, &batch, 0, &flex).into_scalar::<f32>();
    let loss_gpu: f32 = batch_loss(&on_gpu, &cfg, &batch, 0, &wgpu).into_scalar::<f32>();
    assert!(
        (loss_flex - loss_gpu).abs() <= 1e-4 * loss_flex.abs().max(1e-3),
        "loss flex {loss_flex} vs wgpu {loss_gpu}"
    );
}
