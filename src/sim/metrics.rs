//! Exploration metrics.
//!
//! - **Coverage** (FrontierNet protocol): the fraction of GT free-space
//!   voxels (see [`GroundTruth`]) that the map has observed (free or
//!   occupied), on the same voxel grid. Beside it, **correct coverage**
//!   counts only voxels whose state agrees with ground truth
//!   ([`correct_coverage`]): noisy depth marks occupied voxels in free space.
//! - **Chamfer distance** between the reconstruction (P̃) and the observable
//!   GT surface samples: accuracy = mean over reconstructed points of the
//!   squared distance to the nearest GT sample, completeness = the same from
//!   GT to reconstruction; Chamfer = accuracy + completeness, in m² (reported
//!   ×10⁻³ as in the paper). Also the fraction of GT samples within 5 cm of
//!   the reconstruction (recall) and of reconstructed points within 5 cm of
//!   GT (precision).

use glam::{IVec3, Vec3};

use super::ground_truth::GroundTruth;
use crate::geom::floor_ivec3;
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

/// Fraction of GT free voxels the map holds in a state ground truth agrees
/// with: free, or occupied within one voxel (26-neighbourhood) of a GT
/// surface voxel (a surface seen at the map's resolution). A neighbour
/// outside the GT grid counts as surface: the grid ends at the explore
/// bounds, and walls lie partly outside them (on clean `proc:dev-compact`
/// all but 18 of the 10 019 occupied GT free voxels lie at that edge).
///
/// [`coverage`] counts every observed voxel. Noisy depth scatters returns
/// into the air and behind surfaces, where each marks an occupied voxel in
/// free space as seen: on the Van Gogh room a clean path replayed with the
/// noise model scored 87 % coverage against 73 % clean (docs/benchmarks.md,
/// 2026-12-23). Those voxels do not count here. On exact depth the two are
/// equal up to a few voxels.
pub fn correct_coverage(gt: &GroundTruth, map: &dyn MapView) -> f64 {
    if gt.free_count == 0 {
        return 0.0;
    }
    let correct = gt
        .free_voxels()
        .filter(|v| match map.state(*v) {
            VoxelState::Free => true,
            VoxelState::Occupied => is_near_surface(gt, *v),
            VoxelState::Unknown => false,
        })
        .count();
    correct as f64 / gt.free_count as f64
}

/// Number of GT free voxels the map holds occupied more than one voxel from
/// any GT surface voxel: observed, but not correctly ([`correct_coverage`]).
/// Noisy depth puts them in the air and in a band in front of walls.
pub fn occupied_off_surface(gt: &GroundTruth, map: &dyn MapView) -> usize {
    gt.free_voxels()
        .filter(|v| map.state(*v) == VoxelState::Occupied && !is_near_surface(gt, *v))
        .count()
}

/// Whether a GT surface voxel (or the grid's edge) lies in the
/// 26-neighbourhood of `v` or at `v`.
fn is_near_surface(gt: &GroundTruth, v: IVec3) -> bool {
    (-1..=1).any(|dz| {
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                gt.index(v + IVec3::new(dx, dy, dz))
                    .is_none_or(|k| gt.surface[k])
            })
        })
    })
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

/// Exact nearest-point queries over a fixed point set, fast both near the
/// set and far from it. A point within `cell_m` of a query lies in the 27
/// grid cells (of side `cell_m`) around the query's cell, so those are
/// searched first; a query with nothing that near goes to an R*-tree.
///
/// Why not one k-d tree (as before): most GT samples of a partial map are
/// far from P̃ (unseen surface), and kiddo's exact nearest search backtracks
/// through many leaves for those: on the main command's final P̃ with half
/// of it removed, 7 µs a query against 1.3 µs here, and the same squared
/// distances bit for bit (the distances are computed by [`squared_distance`]
/// whichever structure found the point). The R*-tree's boxes fit surfaces
/// tightly, so far queries prune well; the grid answers the near ones
/// faster than either tree.
pub struct NearestPoints {
    /// The points, sorted by grid cell.
    by_cell: Vec<Vec3>,
    cell_m: f32,
    /// Cell → the range of `by_cell` holding its points.
    cells: rustc_hash::FxHashMap<glam::IVec3, (u32, u32)>,
    tree: rstar::RTree<[f32; 3]>,
}

/// The squared distance of the metrics, one formula for every search
/// structure so that their answers agree bit for bit.
fn squared_distance(a: Vec3, b: Vec3) -> f32 {
    let d = a - b;
    d.x * d.x + d.y * d.y + d.z * d.z
}

impl NearestPoints {
    /// `None` for no points. `cell_m` > 0: the near-query reach (the
    /// metrics' 5 cm threshold suits: covered surface is that near).
    pub fn new(points: &[Vec3], cell_m: f32) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        assert!(cell_m > 0.0, "cell size {cell_m}");
        // Each point's cell once; the order within a cell does not matter
        // (the nearest is a minimum).
        let mut keyed: Vec<([i32; 3], Vec3)> = points
            .iter()
            .map(|&p| (floor_ivec3(p / cell_m).to_array(), p))
            .collect();
        keyed.sort_unstable_by_key(|&(k, _)| k);
        let mut cells = rustc_hash::FxHashMap::default();
        let mut run = 0;
        while run < keyed.len() {
            let k = keyed[run].0;
            let end = run + keyed[run..].partition_point(|e| e.0 == k);
            cells.insert(glam::IVec3::from_array(k), (run as u32, (end - run) as u32));
            run = end;
        }
        let by_cell = keyed.into_iter().map(|(_, p)| p).collect();
        let tree = rstar::RTree::bulk_load(points.iter().map(|p| p.to_array()).collect());
        Some(Self {
            by_cell,
            cell_m,
            cells,
            tree,
        })
    }

    /// Squared distance from `q` to its nearest point.
    pub fn nearest_d2(&self, q: Vec3) -> f32 {
        let k = floor_ivec3(q / self.cell_m);
        let mut best = f32::INFINITY;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(&(first, n)) = self.cells.get(&(k + glam::IVec3::new(dx, dy, dz)))
                    else {
                        continue;
                    };
                    for &p in &self.by_cell[first as usize..(first + n) as usize] {
                        best = best.min(squared_distance(p, q));
                    }
                }
            }
        }
        if best <= self.cell_m * self.cell_m {
            return best;
        }
        let near = self
            .tree
            .nearest_neighbor(&q.to_array())
            .expect("non-empty tree");
        squared_distance(Vec3::from_array(*near), q)
    }
}

/// Mean squared distance from `from` to its nearest point in `to`, and the
/// fraction within `within`. The queries run in parallel; the sum runs in
/// input order, so the result does not depend on the thread count.
fn mean_sq_nearest(from: &[Vec3], to: &NearestPoints, within: f32) -> (f64, f64) {
    use rayon::prelude::*;
    let within2 = within * within;
    let d2: Vec<f32> = from.par_iter().map(|&p| to.nearest_d2(p)).collect();
    let mut sum = 0.0f64;
    let mut close = 0usize;
    for d2 in d2 {
        sum += d2 as f64;
        close += (d2 <= within2) as usize;
    }
    let n = from.len().max(1) as f64;
    (sum / n, close as f64 / n)
}

/// Distance within which a point counts as on the other surface (recall
/// and precision), metres.
pub const SURFACE_MATCH_M: f32 = 0.05;

/// Surface metrics of `reconstruction` against `gt` samples. With an empty
/// reconstruction, completeness is the mean squared distance to nothing:
/// reported as infinity (and recall 0).
pub fn surface_metrics(reconstruction: &[Vec3], gt: &[Vec3]) -> SurfaceMetrics {
    surface_metrics_against(
        reconstruction,
        gt,
        NearestPoints::new(gt, SURFACE_MATCH_M).as_ref(),
    )
}

/// [`surface_metrics`] with the GT samples' index built once (`gt_index`
/// of `gt`; `None` when `gt` is empty), as the judge does for a whole episode.
pub fn surface_metrics_against(
    reconstruction: &[Vec3],
    gt: &[Vec3],
    gt_index: Option<&NearestPoints>,
) -> SurfaceMetrics {
    let (Some(gt_index), Some(rec_index)) = (
        gt_index,
        NearestPoints::new(reconstruction, SURFACE_MATCH_M),
    ) else {
        return SurfaceMetrics {
            accuracy_m2: f64::INFINITY,
            completeness_m2: f64::INFINITY,
            chamfer_m2: f64::INFINITY,
            chamfer_e3: f64::INFINITY,
            reconstruction_points: reconstruction.len(),
            gt_points: gt.len(),
            ..Default::default()
        };
    };
    let (accuracy, precision) = mean_sq_nearest(reconstruction, gt_index, SURFACE_MATCH_M);
    let (completeness, recall) = mean_sq_nearest(gt, &rec_index, SURFACE_MATCH_M);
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Points on two walls and a floor patch, and queries on them, near
    /// them and metres away: the index returns the brute-force squared
    /// distance, bit for bit.
    #[test]
    fn nearest_points_match_brute_force_near_and_far() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut points = Vec::new();
        for _ in 0..3000 {
            let (a, b) = (rng.random_range(0.0..3.0f32), rng.random_range(0.0..2.5f32));
            points.push(match rng.random_range(0..3) {
                0 => Vec3::new(0.0, a, b),
                1 => Vec3::new(a, 3.0, b),
                _ => Vec3::new(a, a * 0.3, 0.0),
            });
        }
        let index = NearestPoints::new(&points, SURFACE_MATCH_M).unwrap();
        for i in 0..2000 {
            let reach = [0.01f32, 0.04, 0.2, 4.0][i % 4];
            let base = points[rng.random_range(0..points.len())];
            let q = base
                + reach
                    * Vec3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    );
            let want = points
                .iter()
                .map(|&p| squared_distance(p, q))
                .fold(f32::INFINITY, f32::min);
            assert_eq!(index.nearest_d2(q).to_bits(), want.to_bits(), "query {q}");
        }
        assert!(NearestPoints::new(&[], SURFACE_MATCH_M).is_none());
    }
}
