//! Corruptions 𝒯 applied to clean training chunks (chunk-local frame, metres),
//! each seeded and configurable: region masks (contiguous holes mimicking
//! occlusion and partial coverage), random point drops, anisotropic scaling,
//! shearing, and Gaussian noise of a per-chunk σ — in that order.

use glam::{Mat3, Vec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{Error, Result};

/// Corruption strengths. Each effect is drawn per chunk up to these maxima.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CorruptionConfig {
    /// Gaussian noise σ is uniform in [0, noise_sigma_max_m].
    pub noise_sigma_max_m: f32,
    /// Per-axis scale factors uniform in [1 − s, 1 + s].
    pub scale_max: f32,
    /// Off-diagonal shear terms uniform in [−s, s].
    pub shear_max: f32,
    /// Fraction of points dropped at random, uniform in [0, drop_max].
    pub drop_max: f32,
    /// Number of contiguous holes, uniform in 0..=region_masks_max.
    pub region_masks_max: u32,
    /// Hole radius range, metres.
    pub region_radius_m: (f32, f32),
    /// Chance that a hole is a half-space cut (a missing side) instead of a ball.
    pub half_space_prob: f32,
    /// Never keep fewer points than this.
    pub min_points: usize,
}

impl Default for CorruptionConfig {
    fn default() -> Self {
        Self {
            noise_sigma_max_m: 0.02,
            scale_max: 0.08,
            shear_max: 0.08,
            drop_max: 0.4,
            region_masks_max: 3,
            region_radius_m: (0.15, 0.6),
            half_space_prob: 0.3,
            min_points: 256,
        }
    }
}

impl CorruptionConfig {
    pub fn validate(&self) -> Result<()> {
        let nonneg = [
            ("noise_sigma_max_m", self.noise_sigma_max_m),
            ("scale_max", self.scale_max),
            ("shear_max", self.shear_max),
        ];
        for (n, v) in nonneg {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err(Error::invalid(
                    format!("corruption.{n}"),
                    format!("{v}; expected 0..1"),
                ));
            }
        }
        for (n, v) in [
            ("drop_max", self.drop_max),
            ("half_space_prob", self.half_space_prob),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::invalid(
                    format!("corruption.{n}"),
                    format!("{v}; expected 0..=1"),
                ));
            }
        }
        let (a, b) = self.region_radius_m;
        if !(a > 0.0 && b >= a) {
            return Err(Error::invalid(
                "corruption.region_radius_m",
                "expected 0 < min <= max",
            ));
        }
        Ok(())
    }
}

/// A corrupted copy of `clean` (which stays the target).
pub fn corrupt(clean: &[Vec3], cfg: &CorruptionConfig, rng: &mut ChaCha8Rng) -> Vec<Vec3> {
    let mut pts: Vec<Vec3> = clean.to_vec();
    // Contiguous holes: balls around random points, or half-spaces.
    let holes = rng.random_range(0..=cfg.region_masks_max);
    for _ in 0..holes {
        if pts.len() <= cfg.min_points {
            break;
        }
        let c = pts[rng.random_range(0..pts.len())];
        let keep: Vec<Vec3> = if rng.random_bool(cfg.half_space_prob as f64) {
            let n = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize_or(Vec3::X);
            pts.iter()
                .copied()
                .filter(|p| (*p - c).dot(n) < 0.0)
                .collect()
        } else {
            let r = rng.random_range(cfg.region_radius_m.0..=cfg.region_radius_m.1);
            pts.iter().copied().filter(|p| p.distance(c) > r).collect()
        };
        if keep.len() >= cfg.min_points {
            pts = keep;
        }
    }
    // Random drops.
    let drop = rng.random_range(0.0..=cfg.drop_max);
    let kept: Vec<Vec3> = pts
        .iter()
        .copied()
        .filter(|_| rng.random::<f32>() >= drop)
        .collect();
    if kept.len() >= cfg.min_points {
        pts = kept;
    }
    // Anisotropic scale and shear about the chunk origin.
    let s = |rng: &mut ChaCha8Rng, m: f32| {
        if m > 0.0 {
            rng.random_range(-m..m)
        } else {
            0.0
        }
    };
    let scale = Vec3::new(
        1.0 + s(rng, cfg.scale_max),
        1.0 + s(rng, cfg.scale_max),
        1.0 + s(rng, cfg.scale_max),
    );
    let mut m = Mat3::from_diagonal(scale);
    for (col, row) in [(1, 0), (2, 0), (0, 1), (2, 1), (0, 2), (1, 2)] {
        m.col_mut(col)[row] += s(rng, cfg.shear_max);
    }
    // Gaussian noise with a per-chunk σ.
    let sigma = rng.random_range(0.0..=cfg.noise_sigma_max_m);
    let normal = Normal::new(0.0f32, sigma.max(1e-9)).expect("valid sigma");
    pts.iter()
        .map(|p| m * *p + Vec3::new(normal.sample(rng), normal.sample(rng), normal.sample(rng)))
        .collect()
}
