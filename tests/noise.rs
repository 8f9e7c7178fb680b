//! The noisy-depth model: seeded, bounded, with dropouts at depth edges.

use glam::Mat4;
use scage::sensor::camera::Intrinsics;
use scage::sensor::depth::DepthImage;
use scage::sim::noise::{DepthNoise, apply_depth_noise};

/// Left half at 2 m, right half at 4 m: one vertical depth edge.
fn step_frame() -> DepthImage {
    let k = Intrinsics::from_fov(64, 48, 1.35, 5.0);
    let depth_m = (0..k.pixel_count())
        .map(|i| if i % 64 < 32 { 2.0 } else { 4.0 })
        .collect();
    DepthImage {
        depth_m,
        intrinsics: k,
        world_from_camera: Mat4::IDENTITY,
    }
}

#[test]
fn same_seed_same_noise_other_seed_other_noise() {
    let f = step_frame();
    let n = DepthNoise::default();
    // Bitwise comparison: dropouts are NaN.
    let bits = |seed, frame| -> Vec<u32> {
        let out = apply_depth_noise(&f, &n, seed, frame).unwrap();
        out.depth_m.iter().map(|d| d.to_bits()).collect()
    };
    assert_eq!(bits(3, 0), bits(3, 0));
    assert_ne!(bits(3, 0), bits(4, 0));
    assert_ne!(bits(3, 0), bits(3, 1));
}

#[test]
fn noise_is_small_relative_error_and_drops_edges() {
    let f = step_frame();
    let n = DepthNoise {
        random_dropout: 0.0,
        ..Default::default()
    };
    let mut rel = Vec::new();
    let mut edge_drops = 0;
    let mut interior_drops = 0;
    for seed in 0..20 {
        let out = apply_depth_noise(&f, &n, seed, 0).unwrap();
        for (i, (&clean, &noisy)) in f.depth_m.iter().zip(&out.depth_m).enumerate() {
            let on_edge = i % 64 == 31 || i % 64 == 32;
            if noisy.is_nan() {
                if on_edge {
                    edge_drops += 1
                } else {
                    interior_drops += 1
                }
            } else {
                rel.push((noisy - clean) / clean);
            }
        }
    }
    assert_eq!(interior_drops, 0);
    let edge_pixels = 20 * 2 * 48;
    let frac = edge_drops as f32 / edge_pixels as f32;
    // 1920 Bernoulli draws: within 0.1 of the configured probability.
    assert!(
        (frac - n.edge_dropout).abs() < 0.1,
        "edge dropout {frac}, configured {}",
        n.edge_dropout
    );
    let mean_abs = rel.iter().map(|r| r.abs()).sum::<f32>() / rel.len() as f32;
    assert!(
        mean_abs > 0.005 && mean_abs < 0.1,
        "mean |relative error| {mean_abs}"
    );
}

#[test]
fn zero_noise_is_identity_and_bad_parameters_are_errors() {
    let f = step_frame();
    let zero = DepthNoise {
        scale_sigma: 0.0,
        warp_rel: 0.0,
        sigma_base_m: 0.0,
        sigma_quad_per_m: 0.0,
        edge_rel: 0.05,
        edge_dropout: 0.0,
        random_dropout: 0.0,
    };
    assert_eq!(
        apply_depth_noise(&f, &zero, 1, 0).unwrap().depth_m,
        f.depth_m
    );
    let bad = DepthNoise {
        edge_dropout: 1.5,
        ..Default::default()
    };
    let e = apply_depth_noise(&f, &bad, 1, 0).unwrap_err().to_string();
    assert!(e.contains("edge_dropout"), "{e}");
}
