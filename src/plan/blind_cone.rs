//! The sensor's blind cones along the path the robot drove (beyond the
//! paper, off by default).
//!
//! The robot travels with its camera level (pitch 0), so from a position `c`
//! it never sees surface steeper than half the vertical FOV below or above
//! it: a disk of floor around every position on its path (radius
//! `(c.z − floor) / tan(vfov/2)`, about 1.5 m for a camera at 1.2 m and
//! 77° FOV) and a disk of ceiling above it. A prior that scores "unseen
//! surface is near" is right there, but every move makes a new disk next to
//! the robot, and the utility's 1/d then sends the robot back to look at the
//! floor it just drove over instead of into unseen rooms. This module tells
//! which P̃ points lie in (or within a margin of) such a cone, so a policy
//! can leave them out of the anomaly set.

use std::collections::HashMap;

use glam::Vec3;

/// Camera positions along the driven path (world frame, metres), sampled
/// at most `spacing_m` apart.
#[derive(Clone, Debug, Default)]
pub struct DrivenPath {
    positions: Vec<Vec3>,
    spacing_m: f32,
}

impl DrivenPath {
    pub fn new(spacing_m: f32) -> Self {
        Self {
            positions: Vec::new(),
            spacing_m: spacing_m.max(1e-3),
        }
    }

    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }

    /// Adds a polyline (positions in driving order), densified so that
    /// consecutive samples are at most the spacing apart.
    pub fn add_polyline(&mut self, path: &[Vec3]) {
        if let Some(first) = path.first() {
            self.positions.push(*first);
        }
        for w in path.windows(2) {
            let d = w[1] - w[0];
            let n = (d.length() / self.spacing_m).ceil().max(1.0) as usize;
            for i in 1..=n {
                self.positions.push(w[0] + d * (i as f32 / n as f32));
            }
        }
    }
}

/// True for each point that lies within `margin_m` (horizontally) of the
/// blind cone of a level camera at any of `cameras`: horizontal distance
/// below `|Δz| / tan(vfov/2) + margin_m`. Points within `min_dz_m` of a
/// camera's height are never in its cone (the side walls along a corridor).
///
/// The cameras are bucketed on a horizontal grid, so each point is tested
/// only against those within its largest possible reach: the cost grows
/// with the path's density, not its length.
pub fn in_blind_cones(
    points: &[Vec3],
    cameras: &[Vec3],
    vfov_rad: f32,
    margin_m: f32,
    min_dz_m: f32,
) -> Vec<bool> {
    if cameras.is_empty() {
        return vec![false; points.len()];
    }
    let tan_half = (0.5 * vfov_rad).tan().max(1e-3);
    let mut grid: HashMap<(i32, i32), Vec<Vec3>> = HashMap::new();
    let cell = |x: f32| (x / GRID_CELL_M).floor() as i32;
    let (mut z_lo, mut z_hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for c in cameras {
        grid.entry((cell(c.x), cell(c.y))).or_default().push(*c);
        z_lo = z_lo.min(c.z);
        z_hi = z_hi.max(c.z);
    }
    points
        .iter()
        .map(|p| {
            let max_dz = (p.z - z_lo).abs().max((p.z - z_hi).abs());
            let max_reach = max_dz / tan_half + margin_m;
            let (x0, x1) = (cell(p.x - max_reach), cell(p.x + max_reach));
            let (y0, y1) = (cell(p.y - max_reach), cell(p.y + max_reach));
            (x0..=x1)
                .flat_map(|i| (y0..=y1).map(move |j| (i, j)))
                .filter_map(|k| grid.get(&k))
                .flatten()
                .any(|c| {
                    let dz = (p.z - c.z).abs();
                    if dz < min_dz_m {
                        return false;
                    }
                    let reach = dz / tan_half + margin_m;
                    p.truncate().distance_squared(c.truncate()) < reach * reach
                })
        })
        .collect()
}

/// Surface within this height of the camera is never in its blind cone
/// (walls beside the path), metres.
pub const BLIND_CONE_MIN_DZ_M: f32 = 0.3;

/// Side of the horizontal grid cells the cameras are bucketed in, metres.
const GRID_CELL_M: f32 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;

    const VFOV_77: f32 = 77.32 * std::f32::consts::PI / 180.0;

    #[test]
    fn floor_under_the_path_is_blind_and_floor_far_away_is_not() {
        let mut path = DrivenPath::new(0.25);
        path.add_polyline(&[Vec3::new(0.0, 0.0, 1.2), Vec3::new(2.0, 0.0, 1.2)]);
        assert_eq!(
            path.positions().len(),
            9,
            "2 m at 0.25 m spacing: 9 samples"
        );
        // tan(38.66°) = 0.8, so the floor disk is 1.5 m (+0.1 margin).
        let points = [
            Vec3::new(1.0, 1.55, 0.0), // beside the path's middle, inside 1.6 m
            Vec3::new(1.0, 1.7, 0.0),  // just outside
            Vec3::new(3.55, 0.0, 0.0), // beyond the path's end, inside
            Vec3::new(1.0, 0.5, 1.3),  // wall at camera height, beside the path
            Vec3::new(1.0, 2.0, 2.8),  // ceiling 1.6 m above: disk 2.0 + 0.1
            Vec3::new(1.0, 2.2, 2.8),  // ceiling just outside
        ];
        let blind = in_blind_cones(&points, path.positions(), VFOV_77, 0.1, 0.3);
        assert_eq!(blind, vec![true, false, true, false, true, false]);
    }

    #[test]
    fn the_grid_finds_what_testing_every_camera_finds() {
        let mut path = DrivenPath::new(0.25);
        path.add_polyline(&[
            Vec3::new(0.0, 0.0, 1.2),
            Vec3::new(6.0, 1.0, 1.2),
            Vec3::new(6.5, 7.0, 0.9),
        ]);
        let points: Vec<Vec3> = (0..2000)
            .map(|i| {
                let t = i as f32;
                Vec3::new(
                    (t * 0.618).fract() * 10.0 - 2.0,
                    (t * 0.414).fract() * 10.0 - 2.0,
                    (t * 0.732).fract() * 2.6,
                )
            })
            .collect();
        let (vfov, margin, min_dz) = (VFOV_77, 0.3, 0.3);
        let brute: Vec<bool> = points
            .iter()
            .map(|p| {
                path.positions().iter().any(|c| {
                    let dz = (p.z - c.z).abs();
                    let reach = dz / (0.5 * vfov).tan() + margin;
                    dz >= min_dz && p.truncate().distance(c.truncate()) < reach
                })
            })
            .collect();
        let blind = in_blind_cones(&points, path.positions(), vfov, margin, min_dz);
        assert_eq!(blind, brute);
        let n = blind.iter().filter(|b| **b).count();
        assert!(n > 200 && n < 1800, "a mix of blind and seen points: {n}");
    }

    #[test]
    fn no_driven_path_means_nothing_is_blind() {
        let blind = in_blind_cones(&[Vec3::ZERO], &[], VFOV_77, 0.3, 0.3);
        assert_eq!(blind, vec![false]);
    }
}
