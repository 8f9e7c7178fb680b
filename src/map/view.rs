//! [`MapView`]: the read-only questions planners, metrics and exporters ask
//! of the robot's map, with typed answers (world frame, metres). The CPU map
//! ([`CpuVoxelMap`], also the GPU map's mirror) answers them; a policy only
//! ever holds a `&dyn MapView`, so it cannot write the map or reach the GPU.

use glam::{IVec3, Vec3};

use super::cpu_query::{MapQuery, NO_OCCUPIED};
use super::voxel::VoxelState;
use super::voxel_map_cpu::{CpuVoxelMap, SurfacePoint};
use crate::error::Result;
use crate::geom::Aabb;

/// Read-only access to an occupancy map and its point store P̃.
pub trait MapView {
    /// Voxel edge, metres.
    fn voxel_size(&self) -> f32;
    /// Centre of voxel `v`, metres.
    fn voxel_center(&self, v: IVec3) -> Vec3 {
        (v.as_vec3() + 0.5) * self.voxel_size()
    }
    /// Voxel containing `p` (`None` outside the representable range).
    fn voxel_at(&self, p: Vec3) -> Option<IVec3>;
    /// State of voxel `v`.
    fn state(&self, v: IVec3) -> VoxelState;
    /// State of the voxel containing `p` (unknown outside the range).
    fn state_at(&self, p: Vec3) -> VoxelState {
        self.voxel_at(p)
            .map_or(VoxelState::Unknown, |v| self.state(v))
    }
    /// Is every voxel within `radius_m` (box distance) of `center` known free?
    fn sphere_free(&self, center: Vec3, radius_m: f32) -> Result<bool>;
    /// Is every voxel on the segment `a → b` free (or unknown, when `allow_unknown`)?
    fn segment_free(&self, a: Vec3, b: Vec3, allow_unknown: bool) -> Result<bool>;
    /// Distance from `point` to the nearest occupied voxel's box within
    /// `radius_m`, metres; `None` when there is none in range.
    fn nearest_occupied(&self, point: Vec3, radius_m: f32) -> Result<Option<f32>>;
    /// Frontier voxels (free with an unknown face neighbour), optionally only
    /// those whose centre lies in `bounds`; sorted by (z, y, x).
    fn frontiers(&self, bounds: Option<&Aabb>) -> Vec<IVec3>;
    /// P̃: one mean return per voxel that ended a ray, sorted by voxel.
    fn surface_points(&self) -> Vec<SurfacePoint>;
    /// Every observed voxel with its state, sorted by (z, y, x).
    fn observed_voxels(&self) -> Vec<(IVec3, VoxelState)>;
    /// Calls `visit` for each observed voxel of block `block` (8³ voxels).
    fn visit_observed_in_block(&self, block: IVec3, visit: &mut dyn FnMut(IVec3));
    /// Calls `visit` for every observed voxel and its state, in no particular
    /// order, for voxel heights `z_range` (voxel units, half-open): what an
    /// order-independent pass (a top-down image) needs without sorting the map.
    fn visit_observed(&self, z_range: (i32, i32), visit: &mut dyn FnMut(IVec3, VoxelState));
    /// The strongest state of each voxel column of a rectangle (see
    /// [`CpuVoxelMap::column_states`]): a top-down picture's pixels.
    fn column_states(&self, lo: (i32, i32), size: (u32, u32), z_range: (i32, i32)) -> Vec<u8>;
    /// The smallest voxel range (inclusive) that holds every allocated block,
    /// `None` for an empty map.
    fn allocated_voxel_range(&self) -> Option<(IVec3, IVec3)>;
    /// (free, occupied) voxel counts.
    fn counts(&self) -> (usize, usize);
}

impl MapView for CpuVoxelMap {
    fn voxel_size(&self) -> f32 {
        self.config.voxel_size_m
    }

    fn voxel_at(&self, p: Vec3) -> Option<IVec3> {
        CpuVoxelMap::voxel_at(self, p)
    }

    fn state(&self, v: IVec3) -> VoxelState {
        CpuVoxelMap::state(self, v)
    }

    fn sphere_free(&self, center: Vec3, radius_m: f32) -> Result<bool> {
        Ok(self.query_raw(&MapQuery::SphereFree { center, radius_m })? == 1)
    }

    fn segment_free(&self, a: Vec3, b: Vec3, allow_unknown: bool) -> Result<bool> {
        let q = MapQuery::SegmentFree {
            a,
            b,
            allow_unknown,
        };
        Ok(self.query_raw(&q)? == 1)
    }

    fn nearest_occupied(&self, point: Vec3, radius_m: f32) -> Result<Option<f32>> {
        let raw = self.query_raw(&MapQuery::NearestOccupied { point, radius_m })?;
        Ok((raw != NO_OCCUPIED).then(|| (raw as f32).sqrt() / self.config.fixed_per_m()))
    }

    fn frontiers(&self, bounds: Option<&Aabb>) -> Vec<IVec3> {
        CpuVoxelMap::frontiers(self, bounds)
    }

    fn surface_points(&self) -> Vec<SurfacePoint> {
        CpuVoxelMap::surface_points(self)
    }

    fn observed_voxels(&self) -> Vec<(IVec3, VoxelState)> {
        CpuVoxelMap::observed_voxels(self)
    }

    fn visit_observed(&self, z_range: (i32, i32), visit: &mut dyn FnMut(IVec3, VoxelState)) {
        CpuVoxelMap::visit_observed(self, z_range, visit)
    }

    fn visit_observed_in_block(&self, block: IVec3, visit: &mut dyn FnMut(IVec3)) {
        CpuVoxelMap::visit_observed_in_block(self, block, visit)
    }

    fn column_states(&self, lo: (i32, i32), size: (u32, u32), z_range: (i32, i32)) -> Vec<u8> {
        CpuVoxelMap::column_states(self, lo, size, z_range)
    }

    fn allocated_voxel_range(&self) -> Option<(IVec3, IVec3)> {
        CpuVoxelMap::allocated_voxel_range(self)
    }

    fn counts(&self) -> (usize, usize) {
        CpuVoxelMap::counts(self)
    }
}
