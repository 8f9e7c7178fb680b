//! Writing the CPU map: ray ends of a frame through the integer DDA into
//! log-odds and P̃, the reference twin of `occupancy_raycast.wgsl`,
//! `occupancy_update.wgsl` and `voxel_hash.wgsl`.

use glam::{IVec3, Vec3, Vec4};
use rustc_hash::{FxHashMap as HashMap, FxHashSet as HashSet};

use super::config::MAX_RAY_VOXELS;
use super::dda::Dda;
use super::voxel::{
    FIXED_PER_VOXEL, VOXEL_FRAME_HIT, VOXEL_FRAME_MISS, VOXEL_OBSERVED, VOXELS_PER_BLOCK, block_of,
    local_index, observed_word, to_fixed, voxel_logodds,
};
use super::voxel_map_cpu::{CpuVoxelMap, FrameStats};
use crate::error::{Error, Result};
use crate::sensor::back_project::{RAY_FREE, RAY_HIT};

impl CpuVoxelMap {
    /// Fixed-point ray endpoints, or an error naming the frame for bad input.
    fn fixed_ray(&self, origin: Vec3, end: Vec3) -> Option<(IVec3, IVec3)> {
        let per_m = self.config.fixed_per_m();
        let qa = to_fixed(origin, per_m)?;
        let qb = to_fixed(end, per_m)?;
        let limit = (MAX_RAY_VOXELS * 16) as i32;
        ((qb - qa).abs().max_element() <= limit).then_some((qa, qb))
    }

    /// Integrates one frame: `ends` are ray ends (`w` = 1 hit, 2 free to
    /// range, anything else skipped) seen from `origin`. Mirrors
    /// traverse_rays + apply_frame + the point store kernels.
    pub fn integrate_frame(&mut self, ends: &[Vec4], origin: Vec3) -> Result<FrameStats> {
        if !origin.is_finite() {
            return Err(Error::invalid(
                "sensor origin",
                format!("{origin} is not finite"),
            ));
        }
        let mut stats = FrameStats {
            rays: ends.len(),
            ..Default::default()
        };
        let mut touched: HashSet<IVec3> = HashSet::default();
        // Discretize mode: each frame's distinct (end voxel, kind) pairs, cast once to the voxel centre.
        let mut unique_ends: HashSet<(IVec3, bool)> = HashSet::default();
        let mut representative: HashMap<IVec3, (IVec3, IVec3)> = HashMap::default();
        for (i, e) in ends.iter().enumerate() {
            let kind = e.w;
            if kind != RAY_HIT && kind != RAY_FREE {
                stats.skipped += 1;
                continue;
            }
            let Some((qa, qb)) = self.fixed_ray(origin, e.truncate()) else {
                return Err(Error::invalid(
                    format!("ray {i}"),
                    format!(
                        "ray from {origin} to {} leaves the map's range",
                        e.truncate()
                    ),
                ));
            };
            if self.config.discretize {
                unique_ends.insert((qb >> 4_i32, kind == RAY_HIT));
            } else {
                self.walk(qa, qb, kind == RAY_HIT, &mut touched);
            }
            if kind == RAY_HIT && self.config.discretize {
                // One representative return per voxel and frame: the lowest ray index.
                stats.hits += 1;
                representative.entry(qb >> 4_i32).or_insert((qa, qb));
            } else if kind == RAY_HIT {
                stats.hits += 1;
                self.add_return(qb >> 4_i32, qa, qb);
            } else {
                stats.free_rays += 1;
            }
        }
        for (v, (qa, qb)) in representative {
            self.add_return(v, qa, qb);
        }
        if let Some(qa) = to_fixed(origin, self.config.fixed_per_m()) {
            for (v, hit) in unique_ends {
                let centre = v * FIXED_PER_VOXEL + IVec3::splat(FIXED_PER_VOXEL / 2);
                self.walk(qa, centre, hit, &mut touched);
            }
        }
        // Apply: one clamped log-odds update per flagged voxel ("occupied wins").
        let (l_hit, l_miss, l_min, l_max) = (
            self.config.l_hit(),
            self.config.l_miss(),
            self.config.l_min(),
            self.config.l_max(),
        );
        for b in touched {
            let block = self.blocks.get_mut(&b).expect("touched blocks exist");
            for w in block.iter_mut() {
                if *w & (VOXEL_FRAME_HIT | VOXEL_FRAME_MISS) == 0 {
                    continue;
                }
                let mut l = if *w & VOXEL_OBSERVED != 0 {
                    voxel_logodds(*w)
                } else {
                    0
                };
                l += if *w & VOXEL_FRAME_HIT != 0 {
                    l_hit
                } else {
                    l_miss
                };
                *w = observed_word(l.clamp(l_min, l_max));
            }
        }
        self.frames += 1;
        Ok(stats)
    }

    /// Adds one return (from fixed-point `qa` to `qb`, ending in voxel `v`) to P̃.
    fn add_return(&mut self, v: IVec3, qa: IVec3, qb: IVec3) {
        let corner = v * FIXED_PER_VOXEL;
        let off = (qb - corner).as_uvec3();
        let org = qa - corner;
        let p = self.points.entry(v).or_default();
        for k in 0..3 {
            p.offset_sum[k] = p.offset_sum[k].wrapping_add(off[k]);
            p.origin_sum[k] = p.origin_sum[k].wrapping_add(org[k]);
        }
        p.count += 1;
    }

    /// Twin of `walk` in occupancy_raycast.wgsl: flags the voxels from `qa` to
    /// `qb` as passed, the last one as ended when `hit`.
    fn walk(&mut self, qa: IVec3, qb: IVec3, hit: bool, touched: &mut HashSet<IVec3>) {
        let mut dda = Dda::new(qa, qb);
        let mut b = block_of(dda.v);
        let mut block = self
            .blocks
            .entry(b)
            .or_insert_with(|| Box::new([0; VOXELS_PER_BLOCK]));
        touched.insert(b);
        loop {
            if block_of(dda.v) != b {
                b = block_of(dda.v);
                block = self
                    .blocks
                    .entry(b)
                    .or_insert_with(|| Box::new([0; VOXELS_PER_BLOCK]));
                touched.insert(b);
            }
            let last = dda.done();
            let bit = if last && hit {
                VOXEL_FRAME_HIT
            } else {
                VOXEL_FRAME_MISS
            };
            block[local_index(dda.v)] |= bit;
            if last {
                break;
            }
            dda.step();
        }
    }
}
