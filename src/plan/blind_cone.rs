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
pub fn in_blind_cones(
    points: &[Vec3],
    cameras: &[Vec3],
    vfov_rad: f32,
    margin_m: f32,
    min_dz_m: f32,
) -> Vec<bool> {
    let tan_half = (0.5 * vfov_rad).tan().max(1e-3);
    points
        .iter()
        .map(|p| {
            cameras.iter().any(|c| {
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
    fn no_driven_path_means_nothing_is_blind() {
        let blind = in_blind_cones(&[Vec3::ZERO], &[], VFOV_77, 0.3, 0.3);
        assert_eq!(blind, vec![false]);
    }
}
