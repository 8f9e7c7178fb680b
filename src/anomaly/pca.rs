//! Encoder features → PCA → RGB (the paper's "emergent structure" figure):
//! each P̃ point gets the encoder features of its level-`level` cell (reached
//! through the pooling maps) from the chunk whose core contains it; the
//! three principal components, each stretched between its 2nd and 98th
//! percentile, become red, green and blue.

use glam::Vec3;

use super::chunks::{AnomalyScorer, chunk_input, tiled_chunks};
use super::delta_net::{GeometryTensors, input_tensor};
use super::geometry::{build_geometry, grid_coords};
use super::serialize::Order;
use crate::error::{Error, Result};
use crate::map::SurfacePoint;

/// An error naming `--pca-level` unless the scorer's model has `level`.
pub fn check_level(scorer: &AnomalyScorer, level: usize) -> Result<()> {
    let levels = scorer.meta.model.levels();
    if level >= levels {
        return Err(Error::invalid(
            "--pca-level",
            format!(
                "{level}; the model has levels 0 to {} (0 = finest)",
                levels - 1
            ),
        ));
    }
    Ok(())
}

/// Per-point encoder features at `level` (0 = finest, L-1 = the latent).
pub fn encoder_features(
    scorer: &AnomalyScorer,
    points: &[SurfacePoint],
    level: usize,
) -> Result<Vec<Vec<f32>>> {
    let cfg = &scorer.meta.model;
    check_level(scorer, level)?;
    let device = &scorer.device.device;
    let positions: Vec<Vec3> = points.iter().map(|p| p.position).collect();
    let chunks = tiled_chunks(&positions, scorer.config.chunk_points, scorer.config.cell_m);
    // Each point takes its features from the chunk whose core holds it, as
    // its anomaly score does.
    let mut out: Vec<Option<Vec<f32>>> = vec![None; positions.len()];
    for ch in &chunks {
        let input = chunk_input(
            points,
            ch,
            scorer.meta.data.voxel_m,
            cfg.view_dir_input,
            0,
            false,
        );
        let geo = build_geometry(
            &[grid_coords(&input.positions, cfg.grid_size_m)],
            cfg.levels(),
            cfg.patch_size,
            &Order::ALL,
        );
        let tensors = GeometryTensors::new(&geo, device);
        let x = input_tensor(cfg, [input.as_slices()], device);
        let mut taps = Vec::new();
        scorer.model.encode(x, &tensors, Some(&mut taps));
        let c = cfg.channels[level];
        let feats: Vec<f32> = taps[level]
            .to_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .expect("f32");
        for (j, &m) in ch.core_members().iter().enumerate() {
            // Follow the pooling maps from the point (level 0) to its cell at `level`.
            let mut idx = j;
            for pool in &geo.pools[..level] {
                idx = pool.parent[idx] as usize;
            }
            out[m] = Some(feats[idx * c..(idx + 1) * c].to_vec());
        }
    }
    Ok(out
        .into_iter()
        .map(|f| f.expect("every point is in the core of a chunk"))
        .collect())
}

/// The top-3 principal components of `features`, mapped to RGB.
pub fn pca_rgb(features: &[Vec<f32>]) -> Vec<[u8; 3]> {
    let n = features.len();
    if n == 0 {
        return Vec::new();
    }
    let d = features[0].len();
    // Fit on an evenly strided subsample (≤ 4000 points); project all.
    let fit: Vec<&Vec<f32>> = features.iter().step_by(n.div_ceil(4000).max(1)).collect();
    let mut mean = vec![0.0f64; d];
    for f in &fit {
        for (m, v) in mean.iter_mut().zip(f.iter()) {
            *m += *v as f64 / fit.len() as f64;
        }
    }
    // Covariance (d × d).
    let mut cov = vec![0.0f64; d * d];
    for f in &fit {
        for a in 0..d {
            let xa = f[a] as f64 - mean[a];
            for b in a..d {
                cov[a * d + b] += xa * (f[b] as f64 - mean[b]);
            }
        }
    }
    for a in 0..d {
        for b in 0..a {
            cov[a * d + b] = cov[b * d + a];
        }
    }
    // Power iteration with deflation for 3 components (deterministic start).
    let mut comps: Vec<Vec<f64>> = Vec::new();
    for k in 0..3.min(d) {
        let mut v: Vec<f64> = (0..d)
            .map(|i| ((i * 7 + k * 13) % 11) as f64 + 1.0)
            .collect();
        for _ in 0..200 {
            let mut w = vec![0.0; d];
            for a in 0..d {
                w[a] = (0..d).map(|b| cov[a * d + b] * v[b]).sum();
            }
            for c in &comps {
                let dot: f64 = w.iter().zip(c).map(|(x, y)| x * y).sum();
                for (x, y) in w.iter_mut().zip(c) {
                    *x -= dot * y;
                }
            }
            let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm < 1e-12 {
                break;
            }
            v = w.into_iter().map(|x| x / norm).collect();
        }
        comps.push(v);
    }
    let proj: Vec<Vec<f64>> = comps
        .iter()
        .map(|c| {
            features
                .iter()
                .map(|f| {
                    f.iter()
                        .zip(c)
                        .zip(&mean)
                        .map(|((x, w), m)| (*x as f64 - m) * w)
                        .sum()
                })
                .collect()
        })
        .collect();
    let ranges: Vec<(f64, f64)> = proj
        .iter()
        .map(|p| {
            let mut s = p.clone();
            s.sort_by(|a, b| a.partial_cmp(b).unwrap());
            (
                s[(s.len() as f64 * 0.02) as usize],
                s[((s.len() as f64 * 0.98) as usize).min(s.len() - 1)],
            )
        })
        .collect();
    (0..n)
        .map(|i| {
            let mut rgb = [128u8; 3];
            for (k, (p, (lo, hi))) in proj.iter().zip(&ranges).enumerate() {
                rgb[k] = (255.0 * ((p[i] - lo) / (hi - lo).max(1e-12)).clamp(0.0, 1.0)) as u8;
            }
            rgb
        })
        .collect()
}
