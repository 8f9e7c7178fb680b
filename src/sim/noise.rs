//! Noisy-depth model standing in for monocular metric depth estimates
//! (the paper's Metric3D v2 variant, "SCAGE*").
//!
//! Applied to a clean rendered frame, in this order:
//! 1. a per-frame global scale error `s = exp(N(0, scale_sigma))`;
//! 2. a smooth relative warp (sum of 3 random low-frequency 2D sinusoids,
//!    amplitude `warp_rel`), the typical low-frequency error of monocular
//!    estimators;
//! 3. per-pixel axial noise `N(0, σ(z))`, `σ(z) = sigma_base_m + sigma_quad_per_m * z²`;
//! 4. dropouts: pixels at depth edges (a 4-neighbour differs by more than
//!    `edge_rel * z`) vanish with probability `edge_dropout`, any pixel with
//!    probability `random_dropout`. A dropped pixel becomes NaN ("no
//!    measurement"), unlike 0 ("nothing within range"), so it carves no free space.
//!
//! Seeded per (seed, frame index): the same inputs give the same noise.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{Error, Result};
use crate::sensor::depth::DepthImage;

/// Parameters of [`apply_depth_noise`]. Defaults mimic a good monocular estimator indoors.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DepthNoise {
    pub scale_sigma: f32,
    pub warp_rel: f32,
    pub sigma_base_m: f32,
    pub sigma_quad_per_m: f32,
    pub edge_rel: f32,
    pub edge_dropout: f32,
    pub random_dropout: f32,
}

impl Default for DepthNoise {
    fn default() -> Self {
        Self {
            scale_sigma: 0.03,
            warp_rel: 0.02,
            sigma_base_m: 0.005,
            sigma_quad_per_m: 0.004,
            edge_rel: 0.05,
            edge_dropout: 0.6,
            random_dropout: 0.002,
        }
    }
}

impl DepthNoise {
    /// Rejects negative or non-finite parameters and probabilities outside [0, 1].
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("scale_sigma", self.scale_sigma),
            ("warp_rel", self.warp_rel),
            ("sigma_base_m", self.sigma_base_m),
            ("sigma_quad_per_m", self.sigma_quad_per_m),
            ("edge_rel", self.edge_rel),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    format!("noise.{name}"),
                    format!("{v}; expected ≥ 0"),
                ));
            }
        }
        for (name, v) in [
            ("edge_dropout", self.edge_dropout),
            ("random_dropout", self.random_dropout),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::invalid(
                    format!("noise.{name}"),
                    format!("{v}; expected a probability in [0, 1]"),
                ));
            }
        }
        Ok(())
    }
}

/// Returns a noisy copy of `frame`; `seed` and `frame_index` fix the noise.
pub fn apply_depth_noise(
    frame: &DepthImage,
    noise: &DepthNoise,
    seed: u64,
    frame_index: u64,
) -> Result<DepthImage> {
    noise.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ frame_index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let gauss = Normal::new(0.0f32, 1.0).expect("unit normal");
    let scale = (noise.scale_sigma * gauss.sample(&mut rng)).exp();
    let waves: Vec<(f32, f32, f32, f32)> = (0..3)
        .map(|_| {
            let fu = rng.random_range(0.5f32..2.0) / w as f32;
            let fv = rng.random_range(0.5f32..2.0) / h as f32;
            let phase = rng.random_range(0.0f32..std::f32::consts::TAU);
            let amp = noise.warp_rel * gauss.sample(&mut rng) / 3f32.sqrt();
            (fu, fv, phase, amp)
        })
        .collect();
    let src = &frame.depth_m;
    let valid = |d: f32| d.is_finite() && d > 0.0;
    let mut out = src.clone();
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let z = src[i];
            if !valid(z) {
                continue; // 0 (no return) and NaN stay as they are
            }
            let is_edge = [(0i64, 1i64), (0, -1), (1, 0), (-1, 0)]
                .iter()
                .any(|&(du, dv)| {
                    let (uu, vv) = (u as i64 + du, v as i64 + dv);
                    if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                        return false;
                    }
                    let n = src[vv as usize * w + uu as usize];
                    !valid(n) || (n - z).abs() > noise.edge_rel * z
                });
            let drop_p = if is_edge { noise.edge_dropout } else { 0.0 } + noise.random_dropout;
            // Always draw the same number of samples per pixel so the noise
            // at one pixel does not depend on its neighbours' dropouts.
            let r_drop = rng.random::<f32>();
            let r_axial = gauss.sample(&mut rng);
            if r_drop < drop_p {
                out[i] = f32::NAN;
                continue;
            }
            let warp: f32 = waves
                .iter()
                .map(|&(fu, fv, ph, amp)| {
                    amp * (std::f32::consts::TAU * (fu * u as f32 + fv * v as f32) + ph).sin()
                })
                .sum();
            let sigma = noise.sigma_base_m + noise.sigma_quad_per_m * z * z;
            let noisy = z * scale * (1.0 + warp) + sigma * r_axial;
            out[i] = if noisy > 0.0 { noisy } else { f32::NAN };
        }
    }
    Ok(DepthImage {
        depth_m: out,
        intrinsics: frame.intrinsics,
        world_from_camera: frame.world_from_camera,
    })
}
