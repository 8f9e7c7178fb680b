//! Which points of P̃ the prior is shown. P̃ keeps one mean return for every
//! voxel a ray ever ended in, including returns that later frames carved
//! away: on noisy depth, a wall seen with a per-frame scale error lands a
//! few centimetres in front of where the next frame sees it, and the next
//! frame's rays pass through those voxels and mark them free. The occupancy
//! map has the evidence that such a point is not surface; P̃ does not. The
//! filter lets scoring use it (OctoMap-style: only voxels occupied *now*).

use super::view::MapView;
use super::voxel::VoxelState;
use super::voxel_map_cpu::SurfacePoint;

/// Filter on P̃ before anomaly scoring. The default keeps every point (the
/// paper's P̃).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceFilter {
    /// Keep only points whose voxel the occupancy map holds occupied now
    /// (log-odds at or above the occupied threshold): drops returns that
    /// later rays carved as free.
    pub occupied_only: bool,
    /// Keep only points built from at least this many returns (0 and 1
    /// keep all).
    pub min_returns: u32,
}

impl SurfaceFilter {
    /// True when the filter keeps every point.
    pub fn keeps_all(&self) -> bool {
        !self.occupied_only && self.min_returns <= 1
    }

    /// The points of `points` the filter keeps, in their order.
    pub fn apply(&self, points: Vec<SurfacePoint>, map: &dyn MapView) -> Vec<SurfacePoint> {
        if self.keeps_all() {
            return points;
        }
        points
            .into_iter()
            .filter(|p| p.count >= self.min_returns)
            .filter(|p| !self.occupied_only || map.state(p.voxel) == VoxelState::Occupied)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use glam::{Vec3, Vec4};

    use super::*;
    use crate::map::MapConfig;
    use crate::map::voxel_map_cpu::CpuVoxelMap;
    use crate::sensor::back_project::RAY_HIT;

    /// Integrates one frame of a single ray along +x from the origin, ending at `range_m`.
    fn see_wall_at(map: &mut CpuVoxelMap, range_m: f32) {
        let end = Vec4::new(range_m, 0.02, 0.02, RAY_HIT);
        map.integrate_frame(&[end], Vec3::ZERO).unwrap();
    }

    #[test]
    fn occupied_only_drops_a_return_that_later_rays_carved() {
        let mut map = CpuVoxelMap::new(MapConfig::default()).unwrap();
        // A return at 1.0 m (a wall seen too near), then five frames that
        // see the wall at 1.5 m and so pass through the voxel at 1.0 m.
        see_wall_at(&mut map, 1.0);
        for _ in 0..5 {
            see_wall_at(&mut map, 1.5);
        }
        let all = map.surface_points();
        assert_eq!(all.len(), 2, "P̃ holds both returns");
        let kept = SurfaceFilter {
            occupied_only: true,
            min_returns: 0,
        }
        .apply(all.clone(), &map);
        assert_eq!(kept.len(), 1);
        assert!((kept[0].position.x - 1.5).abs() < 0.05, "{:?}", kept[0]);
        assert_eq!(SurfaceFilter::default().apply(all.clone(), &map), all);
        let by_count = SurfaceFilter {
            occupied_only: false,
            min_returns: 2,
        }
        .apply(all, &map);
        assert_eq!(by_count.len(), 1, "the wall at 1.5 m has 5 returns");
        assert_eq!(by_count[0].count, 5);
    }
}
