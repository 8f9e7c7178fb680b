//! Δ-Net: shapes through every stage, xCPE against a naive neighbour loop,
//! no path from encoder features to the decoder except the latent, Chamfer
//! against brute force, a few training steps reduce the loss, save/load.

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use glam::{UVec3, Vec3};
use rand::{Rng, SeedableRng};
use scage::anomaly::chamfer::{chamfer_brute_force, chamfer_loss};
use scage::anomaly::delta_net::{DeltaNetConfig, GeometryTensors, Preset, SparseConv};
use scage::anomaly::geometry::{build_geometry, grid_coords};
use scage::anomaly::serialize::Order;

/// A chunk of points on two perpendicular planes (a wall corner), metres.
fn corner(n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let (a, b) = (
                rng.random_range(-0.6..0.6f32),
                rng.random_range(-0.6..0.6f32),
            );
            if i % 2 == 0 {
                Vec3::new(a, b, -0.6)
            } else {
                Vec3::new(a, -0.6, b)
            }
        })
        .collect()
}

fn tensor_of(points: &[Vec3], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
    Tensor::<2>::from_data(TensorData::new(flat, [points.len(), 3]), device)
}

fn small_config() -> DeltaNetConfig {
    DeltaNetConfig::new(vec![16, 32, 512], vec![1, 1, 1], vec![1, 1], vec![2, 4, 8])
        .with_patch_size(16)
}

#[test]
fn shapes_through_every_stage() {
    let device = Device::flex();
    let cfg = DeltaNetConfig::preset(Preset::Tiny);
    cfg.validate().unwrap();
    let model = cfg.init(&device);
    let chunks = [corner(300, 1), corner(200, 2)];
    let grids: Vec<Vec<UVec3>> = chunks
        .iter()
        .map(|c| grid_coords(c, cfg.grid_size_m))
        .collect();
    let geo = build_geometry(&grids, cfg.levels(), cfg.patch_size, &Order::ALL);
    let tensors = GeometryTensors::new(&geo, &device);
    let all: Vec<Vec3> = chunks.concat();
    let mut taps = Vec::new();
    let latent = model.encode(tensor_of(&all, &device), &tensors, Some(&mut taps));
    assert_eq!(taps.len(), cfg.levels());
    for (l, t) in taps.iter().enumerate() {
        assert_eq!(t.dims(), [geo.levels[l].len, cfg.channels[l]], "level {l}");
    }
    assert_eq!(latent.dims(), [geo.levels[cfg.levels() - 1].len, 512]);
    let delta = model.decode(latent, &tensors);
    assert_eq!(delta.dims(), [500, 3]);
    // The untrained head starts at Δ = 0.
    let max: f32 = delta.abs().max().into_scalar::<f32>();
    assert_eq!(max, 0.0);
}

#[test]
fn sparse_conv_matches_a_naive_neighbour_loop() {
    let device = Device::flex();
    let c = 4;
    let conv = SparseConv::new(c, &device);
    let pts = corner(60, 3);
    let grid = grid_coords(&pts, 0.05);
    let geo = build_geometry(std::slice::from_ref(&grid), 1, 8, &[Order::Z]);
    let tensors = GeometryTensors::new(&geo, &device);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let feats: Vec<f32> = (0..pts.len() * c)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let x = Tensor::<2>::from_data(TensorData::new(feats.clone(), [pts.len(), c]), &device);
    // What SparseConv::forward computes from the rulebook, and the dense
    // reference from the neighbour table.
    let rows = |t: Tensor<2>| t.to_data().try_into_vec::<f32>().unwrap();
    let out = rows(conv.forward(x.clone(), &tensors.levels[0]));
    let dense = rows(conv.forward_dense(x, &geo.levels[0].neighbors));
    let w: Vec<f32> = conv
        .weight
        .weight
        .val()
        .to_data()
        .try_into_vec::<f32>()
        .unwrap(); // [27c, c]
    let b: Vec<f32> = conv
        .weight
        .bias
        .as_ref()
        .unwrap()
        .val()
        .to_data()
        .try_into_vec::<f32>()
        .unwrap();
    // Naive: for each point and offset, find the neighbour cell by scanning
    // all points, and apply the linear map; then the same LayerNorm.
    let mut naive = vec![0.0f32; pts.len() * c];
    for i in 0..pts.len() {
        for o in 0..c {
            let mut acc = b[o];
            for k in 0..27 {
                let off =
                    glam::IVec3::new(k as i32 % 3 - 1, (k as i32 / 3) % 3 - 1, k as i32 / 9 - 1);
                let want = grid[i].as_ivec3() + off;
                if let Some(j) = (0..pts.len()).find(|&j| grid[j].as_ivec3() == want) {
                    for ci in 0..c {
                        acc += feats[j * c + ci] * w[(k * c + ci) * c + o];
                    }
                }
            }
            naive[i * c + o] = acc;
        }
    }
    let expect: Vec<f32> = conv
        .norm
        .forward(Tensor::<2>::from_data(
            TensorData::new(naive, [pts.len(), c]),
            &device,
        ))
        .to_data()
        .try_into_vec::<f32>()
        .unwrap();
    for (name, got) in [("rulebook", &out), ("dense", &dense)] {
        for (i, (a, e)) in got.iter().zip(&expect).enumerate() {
            assert!(
                (a - e).abs() < 1e-3,
                "{name}: point {} channel {}: {a} vs naive {e}",
                i / c,
                i % c
            );
        }
    }
    // A corner of three faces: most of the 27 cells around a point are empty.
    let occupied: usize = tensors.levels[0]
        .rulebook
        .iter()
        .flatten()
        .map(|(out, _)| out.dims()[0])
        .sum();
    assert!(
        occupied < pts.len() * 27 / 2,
        "{occupied} of {}",
        pts.len() * 27
    );
}

#[test]
fn decoder_depends_on_encoder_features_only_through_the_latent() {
    let device = Device::flex().autodiff();
    let cfg = small_config();
    let mut model = cfg.init(&device);
    // The head starts at zero (Δ = 0), which would block every gradient: randomise it.
    model.head_out = burn::nn::LinearConfig::new(16, 3).init(&device);
    let pts = corner(120, 5);
    let geo = build_geometry(
        &[grid_coords(&pts, 0.05)],
        cfg.levels(),
        cfg.patch_size,
        &Order::ALL,
    );
    let tensors = GeometryTensors::new(&geo, &device);
    // Level-0 encoder features as a leaf we can take gradients for.
    let enc0 =
        Tensor::<2>::random([120, 16], burn::tensor::Distribution::Default, &device).require_grad();
    // Through the latent: a gradient reaches the level-0 features.
    let out = model.decode(model.encode_from(0, enc0.clone(), &tensors, None), &tensors);
    let grads = out.sum().backward();
    let through = enc0.grad(&grads).expect("a gradient through the latent");
    assert!(through.abs().sum().into_scalar::<f32>() > 0.0);
    // With the latent cut, no gradient reaches them: there is no other (skip) path.
    let latent = model
        .encode_from(0, enc0.clone(), &tensors, None)
        .detach()
        .require_grad();
    let out = model.decode(latent.clone(), &tensors);
    let grads = out.sum().backward();
    assert!(
        enc0.grad(&grads).is_none(),
        "decoder output has a path to encoder features besides the latent"
    );
    assert!(latent.grad(&grads).is_some());
}

#[test]
fn chamfer_loss_matches_brute_force() {
    let device = Device::flex();
    let (a, b) = (corner(80, 6), corner(50, 7));
    let shifted: Vec<Vec3> = b
        .iter()
        .map(|p| *p + Vec3::new(0.03, -0.02, 0.01))
        .collect();
    let loss: f32 =
        chamfer_loss(tensor_of(&a, &device), tensor_of(&shifted, &device)).into_scalar::<f32>();
    let reference = chamfer_brute_force(&a, &shifted);
    assert!(
        (loss as f64 - reference).abs() < 1e-6 * (1.0 + reference),
        "{loss} vs {reference}"
    );
}

#[test]
fn training_steps_reduce_the_loss_on_a_tiny_chunk() {
    let device = Device::flex().autodiff();
    let cfg = small_config();
    let mut model = cfg.init_seeded(1, &device);
    let clean = corner(150, 8);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let noisy: Vec<Vec3> = clean
        .iter()
        .map(|p| {
            *p + Vec3::new(
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.03..0.03),
            )
        })
        .collect();
    let geo = build_geometry(
        &[grid_coords(&noisy, 0.05)],
        cfg.levels(),
        cfg.patch_size,
        &Order::ALL,
    );
    let tensors = GeometryTensors::new(&geo, &device);
    let (x, target) = (tensor_of(&noisy, &device), tensor_of(&clean, &device));
    let mut optim = AdamWConfig::new().init();
    let mut losses = Vec::new();
    for _ in 0..30 {
        let pred = x.clone() + model.forward(x.clone(), &tensors);
        let loss = chamfer_loss(pred, target.clone());
        losses.push(loss.clone().into_scalar::<f32>());
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(2e-3, model, grads);
    }
    let first = losses[0];
    let last = losses[losses.len() - 3..].iter().sum::<f32>() / 3.0;
    assert!(last < 0.7 * first, "loss {first} → {last}: {losses:?}");
}

#[test]
fn parameter_counts_of_the_presets() {
    let device = Device::flex();
    let tiny = DeltaNetConfig::preset(Preset::Tiny)
        .init(&device)
        .num_params();
    let base = DeltaNetConfig::preset(Preset::Base)
        .init(&device)
        .num_params();
    eprintln!("parameters: tiny {tiny}, base {base}");
    assert!((1_000_000..3_000_000).contains(&tiny), "tiny {tiny}");
    assert!((35_000_000..60_000_000).contains(&base), "base {base}");
}
