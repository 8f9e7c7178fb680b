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
    /// When a view's position fails validation, try others on the same
    /// anchor before dropping it ([`fallback_positions`]). Views at the
    /// paper's fixed standoff along the normal often land in space no ray
    /// has carved (a floor seen at a grazing angle has unknown space above
    /// it) or against the opposite wall of a narrow room; with noisy depth
    /// nearly all of them did (`policy_stats.funnel`, docs/benchmarks.md).
    /// Off by default (the paper drops invalid views): on proc-dev (start 0,
    /// clean depth) it explored 2.2 points less on average, 2 scenes up and
    /// 8 down (docs/benchmarks.md).
    pub relocate: bool,
    /// Beyond the paper: a cluster on a floor-like or ceiling-like surface
    /// (normal within [`HORIZONTAL_SURFACE_DEG`] of vertical) is viewed
    /// obliquely, from [`OBLIQUE_ELEVATION_DEG`] above (below) the surface
    /// toward the horizontal direction it was seen from, instead of from
    /// straight above (below) along the normal. A ground robot's camera
    /// never sees the floor next to itself, so a prior trained on what the
    /// map misses fires on floor; the paper's view of such an anchor looks
    /// straight down at a floor patch and gains almost nothing.
    pub oblique_horizontal: bool,
}

/// A surface counts as horizontal for [`ViewConfig::oblique_horizontal`]
/// when its normal is within this angle of vertical (set by hand).
pub const HORIZONTAL_SURFACE_DEG: f32 = 30.0;
/// Elevation of an oblique view above a horizontal surface, seen from the
/// anchor (set by hand): the camera looks down at the anchor at this angle,
/// so its upper image edge stays above the horizon (vertical FOV 77°).
pub const OBLIQUE_ELEVATION_DEG: f32 = 30.0;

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
            relocate: false,
            oblique_horizontal: false,
        }
    }
}

/// A candidate view T_k.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CandidateView {
    pub pose: Pose,
    pub anchor: Vec3,
    pub normal: Vec3,
    /// Unit mean direction from the anchor's points toward the sensors that saw them.
    pub sensor_dir: Vec3,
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

/// Surface normal at `anchor` from nearby P̃ points, oriented toward their
/// sensors, and the unit mean direction toward those sensors (the rays that
/// observed the points carved free space along it).
pub fn oriented_normal(
    points: &[SurfacePoint],
    tree: &ImmutableKdTree<f32, 3>,
    anchor: Vec3,
    radius_m: f32,
) -> (Vec3, Vec3) {
    let near = tree
        .query(&anchor.to_array())
        .within::<SquaredEuclidean<f32>>(radius_m * radius_m)
        .unsorted()
        .execute();
    if near.len() < 3 {
        let seen = near
            .first()
            .map(|n| points[n.item as usize].view_dir())
            .unwrap_or(Vec3::Z)
            .normalize_or(Vec3::Z);
        return (seen, seen);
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
    let n = if n.dot(toward_sensor) < 0.0 { -n } else { n };
    (n, toward_sensor.normalize_or(n))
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
            let (normal, sensor_dir) =
                oriented_normal(points, &tree, c.anchor, cfg.normal_radius_m);
            let standoff_m = cfg.d_min_m.max(c.radius_m / (0.5 * cfg.fov_h_rad).tan());
            let direction = if cfg.oblique_horizontal {
                oblique_direction(normal, sensor_dir).unwrap_or(normal)
            } else {
                normal
            };
            let mut p = c.anchor + standoff_m * direction;
            p.z =
                p.z.clamp(floor_z + cfg.height_band_m.0, floor_z + cfg.height_band_m.1);
            CandidateView {
                pose: Pose::looking_at(p, c.anchor),
                anchor: c.anchor,
                normal,
                sensor_dir,
                mean_score: c.mean_score,
                cluster_points: c.members.len(),
                standoff_m,
            }
        })
        .collect()
}

/// The direction from an anchor on a horizontal surface to an oblique view
/// of it ([`ViewConfig::oblique_horizontal`]): [`OBLIQUE_ELEVATION_DEG`]
/// off the surface, on the side of `normal`, toward the horizontal part of
/// `sensor_dir`. `None` for a surface that is not horizontal or was seen
/// from straight above or below.
pub fn oblique_direction(normal: Vec3, sensor_dir: Vec3) -> Option<Vec3> {
    if normal.z.abs() < HORIZONTAL_SURFACE_DEG.to_radians().cos() {
        return None;
    }
    let horizontal = Vec3::new(sensor_dir.x, sensor_dir.y, 0.0);
    if horizontal.length() < 0.1 {
        return None;
    }
    let (sin, cos) = OBLIQUE_ELEVATION_DEG.to_radians().sin_cos();
    Some(cos * horizontal.normalize() + sin * normal.z.signum() * Vec3::Z)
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

/// Why candidate views were dropped by [`validate_views`], and how many
/// were kept at another position.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Rejections {
    /// The robot sphere at the view is not known free space with clearance.
    pub unsafe_position: usize,
    /// An occupied voxel lies between the view and its anchor.
    pub no_line_of_sight: usize,
    /// Views whose own position failed but a fallback position passed
    /// (counted in neither of the above).
    pub relocated: usize,
}

/// Standoff factors and direction blends of [`fallback_positions`], nearest
/// to the nominal view first (set by hand, not tuned).
const FALLBACK_STANDOFF_FACTORS: [f32; 5] = [1.0, 1.25, 0.75, 1.5, 2.0];
const FALLBACK_SENSOR_BLENDS: [f32; 3] = [0.0, 0.5, 1.0];

/// Other camera positions for `v`'s anchor, in the order they are tried:
/// the standoff times 1, 1.25, 0.75, 1.5 and 2, each along the surface
/// normal, halfway to the sensor direction and along the sensor direction
/// (where the rays that saw the anchor carved free space), heights clamped
/// to the band as for the nominal view. The nominal position is not included.
pub fn fallback_positions(v: &CandidateView, cfg: &ViewConfig, floor_z: f32) -> Vec<Vec3> {
    let mut out = Vec::new();
    for f in FALLBACK_STANDOFF_FACTORS {
        for a in FALLBACK_SENSOR_BLENDS {
            if f == 1.0 && a == 0.0 {
                continue;
            }
            let dir = v.normal.lerp(v.sensor_dir, a).normalize_or(v.normal);
            let mut p = v.anchor + f * v.standoff_m * dir;
            p.z =
                p.z.clamp(floor_z + cfg.height_band_m.0, floor_z + cfg.height_band_m.1);
            out.push(p);
        }
    }
    out
}

/// Keeps views where the robot fits (known free) and the anchor is in line
/// of sight; with `cfg.relocate`, a view that fails moves to its first
/// [`fallback_positions`] entry that passes. Also says how many failed each
/// test (the free-space test first) and how many moved.
pub fn validate_views(
    views: Vec<CandidateView>,
    grid: &ClearanceGrid,
    map: &dyn MapView,
    cfg: &ViewConfig,
    floor_z: f32,
) -> (Vec<CandidateView>, Rejections) {
    // Stop one voxel short of the anchor, which lies on the (occupied) surface.
    let line_of_sight = |p: Vec3, anchor: Vec3| {
        let to = anchor - (anchor - p).normalize_or_zero() * (2.0 * map.voxel_size());
        map.segment_free(p, to, true).unwrap_or(false)
    };
    let safe = |p: Vec3| grid.is_safe(p, cfg.robot_radius_m);
    let mut rejected = Rejections::default();
    let mut kept = Vec::new();
    for v in views {
        let p = v.pose.position;
        let failure = if !safe(p) {
            Some(&mut rejected.unsafe_position)
        } else if !line_of_sight(p, v.anchor) {
            Some(&mut rejected.no_line_of_sight)
        } else {
            kept.push(v);
            None
        };
        let Some(count) = failure else { continue };
        let moved = cfg
            .relocate
            .then(|| {
                fallback_positions(&v, cfg, floor_z)
                    .into_iter()
                    .find(|&q| safe(q) && line_of_sight(q, v.anchor))
            })
            .flatten();
        match moved {
            Some(q) => {
                rejected.relocated += 1;
                kept.push(CandidateView {
                    pose: Pose::looking_at(q, v.anchor),
                    standoff_m: q.distance(v.anchor),
                    ..v
                });
            }
            None => *count += 1,
        }
    }
    (kept, rejected)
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

    #[test]
    fn oblique_views_of_floor_look_down_from_the_side_it_was_seen_from() {
        // Floor at z = 0 seen from a camera 2 m to -x and 1.2 m up.
        let pts: Vec<SurfacePoint> = (0..100)
            .map(|i| SurfacePoint {
                voxel: glam::IVec3::new(i % 10, i / 10, 0),
                position: Vec3::new(0.04 * (i % 10) as f32, 0.04 * (i / 10) as f32, 0.0),
                seen_from: Vec3::new(-2.0, 0.2, 1.2),
                count: 1,
            })
            .collect();
        let cluster = Cluster {
            members: (0..100).collect(),
            anchor: Vec3::new(0.2, 0.2, 0.0),
            mean_score: 0.8,
            radius_m: 0.2,
        };
        let paper = views_for_clusters(
            std::slice::from_ref(&cluster),
            &pts,
            &ViewConfig::default(),
            0.0,
        )[0];
        assert!(paper.normal.z > 0.99, "{}", paper.normal);
        assert!(
            paper.pose.forward().z < -0.99,
            "straight down: {}",
            paper.pose.forward()
        );
        let cfg = ViewConfig {
            oblique_horizontal: true,
            ..ViewConfig::default()
        };
        let v = views_for_clusters(&[cluster], &pts, &cfg, 0.0)[0];
        let offset = v.pose.position - v.anchor;
        let elevation = offset.z.atan2(offset.truncate().length()).to_degrees();
        // 30° up toward -x, then raised to the height band's floor (0.4 m).
        assert!(offset.x < -0.6 && offset.y.abs() < 0.05, "{offset}");
        assert!(
            (v.pose.position.z - 0.4).abs() < 1e-4,
            "{}",
            v.pose.position
        );
        assert!(elevation > 29.9 && elevation < 35.0, "{elevation}");
        let down = (v.anchor - v.pose.position).normalize();
        assert!((v.pose.forward() - down).length() < 1e-3);
        // A wall is left to the paper's rule.
        assert_eq!(oblique_direction(Vec3::X, Vec3::new(1.0, 0.0, 0.3)), None);
        // Seen from straight above: no horizontal side to choose.
        assert_eq!(oblique_direction(Vec3::Z, Vec3::Z), None);
    }
}
