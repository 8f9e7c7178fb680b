//! Questions to the CPU map: the raw answers behind [`super::MapView`]'s
//! typed queries (sphere free, segment free, nearest occupied) and frontier
//! extraction.

use glam::{IVec3, Vec3};

use super::config::MAX_RAY_VOXELS;
use super::dda::Dda;
use super::voxel::{FIXED_PER_VOXEL, VoxelState, to_fixed};
use super::voxel_map_cpu::CpuVoxelMap;
use crate::error::{Error, Result};
use crate::geom::Aabb;

/// A planner's question to the map (metres, world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MapQuery {
    /// State of the voxel containing the point.
    State(Vec3),
    /// Is every voxel within `radius_m` of `center` (box distance) known free?
    SphereFree { center: Vec3, radius_m: f32 },
    /// Is every voxel on the segment free (unknown allowed when `allow_unknown`)?
    SegmentFree {
        a: Vec3,
        b: Vec3,
        allow_unknown: bool,
    },
    /// Distance to the nearest occupied voxel within `radius_m` (`None` if none).
    NearestOccupied { point: Vec3, radius_m: f32 },
}

/// Largest radius a sphere/nearest query may use, metres.
pub const MAX_QUERY_RADIUS_M: f32 = 2.0;
/// Raw answer of a nearest-occupied query with nothing in range.
pub use crate::gpu::constants::NO_OCCUPIED;

impl CpuVoxelMap {
    /// Converts a radius to fixed units, checking its range.
    fn radius_fixed(&self, radius_m: f32) -> Result<u32> {
        if !(radius_m.is_finite() && (0.0..=MAX_QUERY_RADIUS_M).contains(&radius_m)) {
            return Err(Error::invalid(
                "query radius",
                format!("{radius_m} m; expected 0..={MAX_QUERY_RADIUS_M} m"),
            ));
        }
        Ok((radius_m * self.config.fixed_per_m()).round() as u32)
    }

    /// Raw answer of a query (state code, 1/0, or d² in fixed units²);
    /// [`super::MapView`] turns these into typed answers.
    pub(super) fn query_raw(&self, q: &MapQuery) -> Result<u32> {
        let per_m = self.config.fixed_per_m();
        let fixed = |p: Vec3| to_fixed(p, per_m);
        Ok(match *q {
            MapQuery::State(p) => fixed(p).map_or(0, |q| self.state(q >> 4_i32) as u32),
            MapQuery::SphereFree { center, radius_m } => {
                let r = self.radius_fixed(radius_m)?;
                fixed(center).map_or(0, |q| self.scan_ball(q, r, true))
            }
            MapQuery::NearestOccupied { point, radius_m } => {
                let r = self.radius_fixed(radius_m)?;
                fixed(point).map_or(NO_OCCUPIED, |q| self.scan_ball(q, r, false))
            }
            MapQuery::SegmentFree {
                a,
                b,
                allow_unknown,
            } => match (fixed(a), fixed(b)) {
                (Some(qa), Some(qb)) => {
                    if (qb - qa).abs().max_element() > (MAX_RAY_VOXELS * 16) as i32 {
                        return Err(Error::invalid(
                            "segment query",
                            format!("{a} → {b} is longer than {MAX_RAY_VOXELS} voxels"),
                        ));
                    }
                    self.segment_free(qa, qb, allow_unknown) as u32
                }
                _ => 0,
            },
        })
    }

    fn segment_free(&self, qa: IVec3, qb: IVec3, allow_unknown: bool) -> bool {
        let mut dda = Dda::new(qa, qb);
        loop {
            match self.state(dda.v) {
                VoxelState::Occupied => return false,
                VoxelState::Unknown if !allow_unknown => return false,
                _ => {}
            }
            if dda.done() {
                return true;
            }
            dda.step();
        }
    }

    /// Twin of `scan_ball`: sphere-free (1/0) or nearest occupied d² (fixed units²).
    fn scan_ball(&self, q: IVec3, r: u32, want_free: bool) -> u32 {
        let ri = r as i32;
        let lo = (q - IVec3::splat(ri)) >> 4_i32;
        let hi = (q + IVec3::splat(ri)) >> 4_i32;
        let r2 = r * r;
        let mut best = NO_OCCUPIED;
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let v = IVec3::new(x, y, z);
                    let d2 = box_distance2(q, v);
                    if d2 > r2 {
                        continue;
                    }
                    let s = self.state(v);
                    if want_free {
                        if s != VoxelState::Free {
                            return 0;
                        }
                    } else if s == VoxelState::Occupied {
                        best = best.min(d2);
                    }
                }
            }
        }
        if want_free { 1 } else { best }
    }

    /// Frontier voxels: free voxels with an unknown face neighbour, optionally
    /// only those whose centre lies in `bounds`. Sorted by coordinate.
    pub fn frontiers(&self, bounds: Option<&Aabb>) -> Vec<IVec3> {
        const N6: [IVec3; 6] = crate::geom::FACE_NEIGHBOURS;
        let mut out: Vec<IVec3> = self
            .observed_voxels()
            .into_iter()
            .filter(|(v, s)| {
                *s == VoxelState::Free
                    && bounds.is_none_or(|b| b.contains(self.voxel_center(*v)))
                    && N6
                        .iter()
                        .any(|d| self.state(*v + *d) == VoxelState::Unknown)
            })
            .map(|(v, _)| v)
            .collect();
        out.sort_by_key(|v| (v.z, v.y, v.x));
        out
    }
}

/// Squared distance (fixed units²) from `q` to voxel `v`'s box.
pub fn box_distance2(q: IVec3, v: IVec3) -> u32 {
    let lo = v * FIXED_PER_VOXEL;
    let hi = lo + IVec3::splat(FIXED_PER_VOXEL - 1);
    let d = (lo - q).max(q - hi).max(IVec3::ZERO).as_uvec3();
    d.dot(d)
}
