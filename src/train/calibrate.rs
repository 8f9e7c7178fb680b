//! The scale of the calibrated score (issue 13): a model's |Δ| on complete
//! surface. Complete training apartments (seeds from
//! [`crate::scene::suite::TRAINING_SEED_BASE`], the GT surface
//! voxel-downsampled like P̃) are scored exactly as exploration scores P̃,
//! and the 99th percentile of |Δ| over their points is what
//! [`crate::anomaly::chunks::Normalisation::Calibrated`] divides by: on a
//! complete map about 1 % of points then reach τ = 0.5.

use glam::Vec3;

use super::data::TrainingData;
use crate::anomaly::backend::ModelDevice;
use crate::anomaly::chunks::{AnomalyScorer, ScoreConfig};
use crate::anomaly::delta_net::DeltaNet;
use crate::anomaly::weights::ModelMeta;
use crate::error::{Error, Result};
use crate::geom::floor_ivec3;
use crate::map::SurfacePoint;

/// P̃-like points at `positions`: one return each, seen from where it lies
/// (no sensor: a model with view-direction input reads a zero direction).
pub fn as_surface(positions: &[Vec3], voxel_m: f32) -> Vec<SurfacePoint> {
    positions
        .iter()
        .map(|p| SurfacePoint {
            voxel: floor_ivec3(*p / voxel_m),
            position: *p,
            seen_from: *p,
            count: 1,
        })
        .collect()
}

/// The `q` quantile (0..=1) of `values` (nearest rank); NaN when empty.
pub fn quantile(values: &mut [f32], q: f32) -> f32 {
    if values.is_empty() {
        return f32::NAN;
    }
    values.sort_by(f32::total_cmp);
    let i = ((values.len() - 1) as f32 * q.clamp(0.0, 1.0)).round() as usize;
    values[i]
}

/// The 99th percentile of `model`'s |Δ| on `scenes` complete training
/// apartments, metres.
pub fn complete_q99(
    model: &DeltaNet,
    meta: &ModelMeta,
    device: &ModelDevice,
    scenes: usize,
) -> Result<f32> {
    if scenes == 0 {
        return Err(Error::invalid("scenes", "expected at least 1"));
    }
    let data = TrainingData::procedural(scenes, meta.data)?;
    let mut scorer = AnomalyScorer::new(
        model.clone(),
        meta.clone(),
        device.clone(),
        ScoreConfig {
            chunk_points: meta.data.chunk_points,
            ..Default::default()
        },
    );
    let mut raw = Vec::new();
    for cloud in &data.clouds {
        let points = as_surface(&cloud.points, meta.data.voxel_m);
        raw.extend(scorer.score(&points)?.raw);
    }
    Ok(quantile(&mut raw, 0.99))
}
