//! Exploration metrics.
//!
//! - **Coverage** (FrontierNet protocol): the fraction of GT free-space
//!   voxels (see [`GroundTruth`]) that the map has observed (free or
//!   occupied), on the same voxel grid.
//! - **Chamfer distance** between the reconstruction (P̃) and the observable
//!   GT surface samples: accuracy = mean over reconstructed points of the
//!   squared distance to the nearest GT sample, completeness = the same from
//!   GT to reconstruction; Chamfer = accuracy + completeness, in m² (reported
//!   ×10⁻³ as in the paper). Also the fraction of GT samples within 5 cm of
//!   the reconstruction (recall) and of reconstructed points within 5 cm of
//!   GT (precision).

use glam::Vec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::ground_truth::GroundTruth;
use crate::map::{MapView, VoxelState};

/// Fraction of GT free voxels the map has observed.
pub fn coverage(gt: &GroundTruth, map: &dyn MapView) -> f64 {
    if gt.free_count == 0 {
        return 0.0;
    }
    let seen = gt
        .free_voxels()
        .filter(|v| map.state(*v) != VoxelState::Unknown)
        .count();
    seen as f64 / gt.free_count as f64
}

/// Chamfer and related surface metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SurfaceMetrics {
    pub accuracy_m2: f64,
    pub completeness_m2: f64,
    pub chamfer_m2: f64,
    /// `chamfer_m2 × 10³`, the paper's unit.
    pub chamfer_e3: f64,
    pub recall_5cm: f64,
    pub precision_5cm: f64,
    pub reconstruction_points: usize,
    pub gt_points: usize,
}

/// Mean squared distance from `from` to its nearest point in `to` (the
/// tree of `to_points`), and the fraction within `within`. The queries run
/// in parallel over runs of consecutive points; the sum runs in input
/// order, so the result does not depend on the thread count.
///
/// Each query starts from a bound: the distance to the nearest point of the
/// previous query (its neighbour in the input, which is spatially ordered:
/// P̃ and the GT samples both by voxel, see `GroundTruth::build`). The exact nearest lies
/// within that bound, so a bounded search returns the same distance as an
/// unbounded one; it only visits fewer nodes, which matters for samples far
/// from a sparse map (completeness early in an episode), where an unbounded
/// search starts from a poor first candidate and visits many leaves.
fn mean_sq_nearest(
    from: &[Vec3],
    to: &ImmutableKdTree<f32, 3>,
    to_points: &[[f32; 3]],
    within: f32,
) -> (f64, f64) {
    use rayon::prelude::*;
    let within2 = within * within;
    let one = std::num::NonZeroUsize::MIN;
    let d2: Vec<f32> = from
        .par_chunks(1024)
        .flat_map_iter(|run| {
            let mut prev: Option<usize> = None;
            run.iter()
                .map(move |p| {
                    let q = p.to_array();
                    let bounded = prev.and_then(|i| {
                        let b = Vec3::from_array(to_points[i]).distance_squared(*p);
                        // Slack for rounding: the bound is this point's own distance.
                        let r = b * (1.0 + 1e-5) + 1e-12;
                        to.query(&q)
                            .nearest_n::<SquaredEuclidean<f32>>(one)
                            .within(r)
                            .execute()
                            .first()
                            .map(|n| (n.distance, n.item as usize))
                    });
                    let (d, item) = bounded.unwrap_or_else(|| {
                        let n = to
                            .query(&q)
                            .nearest_one::<SquaredEuclidean<f32>>()
                            .execute();
                        (n.distance, n.item as usize)
                    });
                    prev = Some(item);
                    d
                })
                .collect::<Vec<f32>>()
        })
        .collect();
    let mut sum = 0.0f64;
    let mut close = 0usize;
    for d2 in d2 {
        sum += d2 as f64;
        close += (d2 <= within2) as usize;
    }
    let n = from.len().max(1) as f64;
    (sum / n, close as f64 / n)
}

/// Surface metrics of `reconstruction` against `gt` samples. With an empty
/// reconstruction, completeness is the mean squared distance to nothing:
/// reported as infinity (and recall 0).
pub fn surface_metrics(reconstruction: &[Vec3], gt: &[Vec3]) -> SurfaceMetrics {
    let arrays = |v: &[Vec3]| v.iter().map(|p| p.to_array()).collect::<Vec<[f32; 3]>>();
    if reconstruction.is_empty() || gt.is_empty() {
        return SurfaceMetrics {
            accuracy_m2: f64::INFINITY,
            completeness_m2: f64::INFINITY,
            chamfer_m2: f64::INFINITY,
            chamfer_e3: f64::INFINITY,
            reconstruction_points: reconstruction.len(),
            gt_points: gt.len(),
            ..Default::default()
        };
    }
    let (gt_points, rec_points) = (arrays(gt), arrays(reconstruction));
    let gt_tree = ImmutableKdTree::<f32, 3>::new_from_slice(&gt_points).expect("non-empty");
    let rec_tree = ImmutableKdTree::<f32, 3>::new_from_slice(&rec_points).expect("non-empty");
    let (accuracy, precision) = mean_sq_nearest(reconstruction, &gt_tree, &gt_points, 0.05);
    let (completeness, recall) = mean_sq_nearest(gt, &rec_tree, &rec_points, 0.05);
    SurfaceMetrics {
        accuracy_m2: accuracy,
        completeness_m2: completeness,
        chamfer_m2: accuracy + completeness,
        chamfer_e3: 1e3 * (accuracy + completeness),
        recall_5cm: recall,
        precision_5cm: precision,
        reconstruction_points: reconstruction.len(),
        gt_points: gt.len(),
    }
}

/// Coverage kept up to date from the blocks each frame touched, instead of
/// scanning all GT free voxels every step (same value as [`coverage`]).
pub struct CoverageTracker {
    counted: Vec<bool>,
    seen: usize,
}

impl CoverageTracker {
    pub fn new(gt: &GroundTruth) -> Self {
        Self {
            counted: vec![false; gt.free.len()],
            seen: 0,
        }
    }

    /// Adds the observed GT free voxels of `blocks`.
    pub fn update(&mut self, gt: &GroundTruth, map: &dyn MapView, blocks: &[glam::IVec3]) {
        for b in blocks {
            map.visit_observed_in_block(*b, &mut |v| {
                if let Some(k) = gt.index(v)
                    && gt.free[k]
                    && !self.counted[k]
                {
                    self.counted[k] = true;
                    self.seen += 1;
                }
            });
        }
    }

    pub fn coverage(&self, gt: &GroundTruth) -> f64 {
        if gt.free_count == 0 {
            0.0
        } else {
            self.seen as f64 / gt.free_count as f64
        }
    }
}
