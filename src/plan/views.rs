//! views: one 6-DoF camera pose per anomaly cluster (paper, "Exploration
//! using Scene Anomalies").
//!
//! For cluster C_k with anchor a_k: n̂_k is the local surface normal (PCA of
//! P̃ within `normal_radius_m` of a_k) oriented toward where those points were
//! seen from, so the view lies in observed free space; r_k the cluster
//! radius; standoff `d = max(d_min, r_k / tan(FOV_h / 2))`; camera position
//! `P = a_k + d·n̂_k` (height clamped to the robot's band) looking at a_k.
//! Views closer than `merge_dist_m` with directions within
//! `merge_angle_rad` are merged (keeping the higher s̄). A view is valid when
//! the robot fits at P in known-free space and the line of sight P → a_k
//! crosses no occupied voxel (unknown space may lie in between).

use glam::{Mat3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::clearance::ClearanceGrid;
use super::cluster::Cluster;
use crate::map::{MapView, SurfacePoint};
use crate::sensor::camera::Pose;

/// View generation settings.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewConfig {
    pub d_min_m: f32,
    /// The sensor's horizontal field of view.
    pub fov_h_rad: f32,
    pub normal_radius_m: f32,
    pub merge_dist_m: f32,
    pub merge_angle_rad: f32,
    /// Allowed camera heights, metres above the explore bounds' floor.
    pub height_band_m: (f32, f32),
    pub robot_radius_m: f32,
}

impl Default for ViewConfig {
    fn default() -> Self {
        Self {
            d_min_m: 0.8,
            fov_h_rad: 77.32f32.to_radians(),
            normal_radius_m: 0.25,
            merge_dist_m: 0.5,
            merge_angle_rad: 30f32.to_radians(),
            height_band_m: (0.4, 1.8),
            robot_radius_m: 0.2,
        }
    }
}

/// A candidate view T_k.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CandidateView {
    pub pose: Pose,
    pub anchor: Vec3,
    pub normal: Vec3,
    /// s̄_k of the cluster (the largest of merged clusters).
    pub mean_score: f32,
    pub cluster_points: usize,
    pub standoff_m: f32,
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix (Jacobi).
pub fn smallest_eigenvector(m: Mat3) -> Vec3 {
    let mut a = m.to_cols_array_2d();
    let mut v = Mat3::IDENTITY.to_cols_array_2d();
    for _ in 0..32 {
        // Largest off-diagonal element.
        let (mut p, mut q, mut max) = (0, 1, a[1][0].abs());
        for (i, j) in [(0, 2), (1, 2)] {
            if a[j][i].abs() > max {
                p = i;
                q = j;
                max = a[j][i].abs();
            }
        }
        if max < 1e-12 {
            break;
        }
        let theta = 0.5 * (a[q][q] - a[p][p]) / a[q][p];
        let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
        let c = 1.0 / (t * t + 1.0).sqrt();
        let s = t * c;
        let mut r = Mat3::IDENTITY.to_cols_array_2d();
        r[p][p] = c;
        r[q][q] = c;
        r[q][p] = s;
        r[p][q] = -s;
        let rm = Mat3::from_cols_array_2d(&r);
        let am = rm.transpose() * Mat3::from_cols_array_2d(&a) * rm;
        a = am.to_cols_array_2d();
        v = (Mat3::from_cols_array_2d(&v) * rm).to_cols_array_2d();
    }
    let k = (0..3)
        .min_by(|&i, &j| a[i][i].partial_cmp(&a[j][j]).unwrap())
        .unwrap();
    Vec3::from(v[k]).normalize_or(Vec3::Z)
}

/// Surface normal at `anchor` from nearby P̃ points, oriented toward their sensors.
pub fn oriented_normal(
    points: &[SurfacePoint],
    tree: &ImmutableKdTree<f32, 3>,
    anchor: Vec3,
    radius_m: f32,
) -> Vec3 {
    let near = tree
        .query(&anchor.to_array())
        .within::<SquaredEuclidean<f32>>(radius_m * radius_m)
        .unsorted()
        .execute();
    if near.len() < 3 {
        let seen = near
            .first()
            .map(|n| points[n.item as usize].view_dir())
            .unwrap_or(Vec3::Z);
        return seen.normalize_or(Vec3::Z);
    }
    let idx: Vec<usize> = near.iter().map(|n| n.item as usize).collect();
    let mean = idx.iter().map(|&i| points[i].position).sum::<Vec3>() / idx.len() as f32;
    let mut cov = Mat3::ZERO;
    for &i in &idx {
        let d = points[i].position - mean;
        cov += Mat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    let n = smallest_eigenvector(cov);
    let toward_sensor = idx.iter().map(|&i| points[i].view_dir()).sum::<Vec3>();
    if n.dot(toward_sensor) < 0.0 { -n } else { n }
}

/// One view per cluster.
pub fn views_for_clusters(
    clusters: &[Cluster],
    points: &[SurfacePoint],
    cfg: &ViewConfig,
    floor_z: f32,
) -> Vec<CandidateView> {
    if points.is_empty() {
        return Vec::new();
    }
    let arr: Vec<[f32; 3]> = points.iter().map(|p| p.position.to_array()).collect();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&arr).expect("non-empty");
    clusters
        .iter()
        .map(|c| {
            let normal = oriented_normal(points, &tree, c.anchor, cfg.normal_radius_m);
            let standoff_m = cfg.d_min_m.max(c.radius_m / (0.5 * cfg.fov_h_rad).tan());
            let mut p = c.anchor + standoff_m * normal;
            p.z =
                p.z.clamp(floor_z + cfg.height_band_m.0, floor_z + cfg.height_band_m.1);
            CandidateView {
                pose: Pose::looking_at(p, c.anchor),
                anchor: c.anchor,
                normal,
                mean_score: c.mean_score,
                cluster_points: c.members.len(),
                standoff_m,
            }
        })
        .collect()
}

/// Merges overlapping views: greedily by decreasing s̄, a view joins a kept one
/// within `merge_dist_m` whose viewing direction is within `merge_angle_rad`.
pub fn merge_views(mut views: Vec<CandidateView>, cfg: &ViewConfig) -> Vec<CandidateView> {
    views.sort_by(|a, b| {
        b.mean_score
            .partial_cmp(&a.mean_score)
            .unwrap()
            .then(b.cluster_points.cmp(&a.cluster_points))
    });
    let mut kept: Vec<CandidateView> = Vec::new();
    for v in views {
        let overlaps = kept.iter_mut().find(|k| {
            k.pose.position.distance(v.pose.position) < cfg.merge_dist_m
                && k.pose.forward().angle_between(v.pose.forward()) < cfg.merge_angle_rad
        });
        match overlaps {
            Some(k) => k.cluster_points += v.cluster_points,
            None => kept.push(v),
        }
    }
    kept
}

/// Keeps views where the robot fits (known free) and the anchor is in line of sight.
pub fn validate_views(
    views: Vec<CandidateView>,
    grid: &ClearanceGrid,
    map: &dyn MapView,
    cfg: &ViewConfig,
) -> Vec<CandidateView> {
    views
        .into_iter()
        .filter(|v| {
            let p = v.pose.position;
            if !grid.is_safe(p, cfg.robot_radius_m) {
                return false;
            }
            // Stop one voxel short of the anchor, which lies on the (occupied) surface.
            let to = v.anchor - (v.anchor - p).normalize_or_zero() * (2.0 * map.voxel_size());
            map.segment_free(p, to, true).unwrap_or(false)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smallest_eigenvector_of_a_flat_cloud_is_its_normal() {
        let mut cov = Mat3::ZERO;
        for (x, y) in [
            (1.0f32, 0.0),
            (0.0, 1.0),
            (-1.0, 0.0),
            (0.0, -1.0),
            (0.7, 0.7),
        ] {
            let d = Vec3::new(x, y, 0.001 * x);
            cov += Mat3::from_cols(d * d.x, d * d.y, d * d.z);
        }
        let n = smallest_eigenvector(cov);
        assert!(n.z.abs() > 0.99, "{n}");
    }

    #[test]
    fn standoff_follows_the_cluster_radius() {
        let cfg = ViewConfig::default();
        let pts: Vec<SurfacePoint> = (0..50)
            .map(|i| SurfacePoint {
                voxel: glam::IVec3::new(i, 0, 0),
                position: Vec3::new(3.0, -1.0 + 0.04 * i as f32, 1.0 + 0.01 * (i % 7) as f32),
                seen_from: Vec3::new(0.0, 0.0, 1.0),
                count: 1,
            })
            .collect();
        // A wall at x = 3 seen from x = 0: the view sits in front of it, toward -x.
        let big = Cluster {
            members: (0..50).collect(),
            anchor: Vec3::new(3.0, 0.0, 1.0),
            mean_score: 0.8,
            radius_m: 1.2,
        };
        let v = views_for_clusters(&[big], &pts, &cfg, 0.0)[0];
        let d = 1.2 / (0.5 * cfg.fov_h_rad).tan();
        assert!((v.standoff_m - d).abs() < 1e-5 && v.standoff_m > cfg.d_min_m);
        assert!(v.normal.x < -0.9, "normal {}", v.normal);
        assert!((v.pose.forward() - Vec3::X).length() < 0.1);
        let small = Cluster {
            members: (0..50).collect(),
            anchor: Vec3::new(3.0, 0.0, 1.0),
            mean_score: 0.8,
            radius_m: 0.1,
        };
        assert_eq!(
            views_for_clusters(&[small], &pts, &cfg, 0.0)[0].standoff_m,
            cfg.d_min_m
        );
    }
}
