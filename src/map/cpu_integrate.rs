//! Writing the CPU map: ray ends of a frame through the integer DDA into
//! log-odds and P̃, the reference twin of `occupancy_raycast.wgsl`,
//! `occupancy_update.wgsl` and `voxel_hash.wgsl`.

use glam::{IVec3, Vec3, Vec4};
use rayon::prelude::*;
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
        self.integrate_frame_touched(ends, origin)
            .map(|(stats, _)| stats)
    }

    /// [`Self::integrate_frame`], also returning the blocks the frame
    /// touched (each once, unordered): the twin of the GPU map's
    /// `last_touched` after a mirror sync.
    ///
    /// In discretize mode the per-pixel pass and the walks run on the rayon
    /// pool. Every update is order independent (flags are OR-ed, each voxel
    /// gets one return per frame, chosen as the lowest ray index as the
    /// kernel does), so the map is the same on any number of threads.
    pub fn integrate_frame_touched(
        &mut self,
        ends: &[Vec4],
        origin: Vec3,
    ) -> Result<(FrameStats, Vec<IVec3>)> {
        if !origin.is_finite() {
            return Err(Error::invalid(
                "sensor origin",
                format!("{origin} is not finite"),
            ));
        }
        let (stats, touched) = if self.config.discretize {
            self.integrate_discretized(ends, origin)?
        } else {
            self.integrate_every_ray(ends, origin)?
        };
        self.apply_frame(&touched);
        self.frames += 1;
        Ok((stats, touched))
    }

    /// Every ray walked to its end (not discretized), one at a time.
    fn integrate_every_ray(
        &mut self,
        ends: &[Vec4],
        origin: Vec3,
    ) -> Result<(FrameStats, Vec<IVec3>)> {
        let mut stats = FrameStats {
            rays: ends.len(),
            ..Default::default()
        };
        let mut flags = FrameFlags::new(None);
        for (i, e) in ends.iter().enumerate() {
            let kind = e.w;
            if kind != RAY_HIT && kind != RAY_FREE {
                stats.skipped += 1;
                continue;
            }
            let (qa, qb) = self.checked_ray(i, origin, e.truncate())?;
            flags.walk(qa, qb, kind == RAY_HIT);
            if kind == RAY_HIT {
                stats.hits += 1;
                self.add_return(qb >> 4_i32, qa, qb);
            } else {
                stats.free_rays += 1;
            }
        }
        Ok((stats, self.add_flags(flags)))
    }

    /// Discretize mode: each frame's distinct (end voxel, kind) pairs, cast
    /// once to the voxel centre; one representative return per hit voxel.
    fn integrate_discretized(
        &mut self,
        ends: &[Vec4],
        origin: Vec3,
    ) -> Result<(FrameStats, Vec<IVec3>)> {
        let per_m = self.config.fixed_per_m();
        let this = &*self;
        // Per-pixel pass over index ranges; merged in range order, so the
        // first ray to reach a voxel stays its representative.
        let chunk = ends
            .len()
            .div_ceil(4 * rayon::current_num_threads())
            .max(1024);
        let parts: Vec<Result<FramePart>> = ends
            .par_chunks(chunk)
            .enumerate()
            .map(|(c, rays)| this.distinct_ends(c * chunk, rays, origin))
            .collect();
        let mut stats = FrameStats {
            rays: ends.len(),
            ..Default::default()
        };
        // The distinct ends in pixel order (first seen first): neighbouring
        // pixels' walks then run one after another through the same
        // blocks, which keeps a thread's flag blocks in cache.
        let mut seen: HashSet<(IVec3, bool)> = HashSet::default();
        let mut unique: Vec<(IVec3, bool)> = Vec::new();
        let mut representative: HashMap<IVec3, (IVec3, IVec3)> = HashMap::default();
        for part in parts {
            let part = part?;
            stats.hits += part.stats.hits;
            stats.free_rays += part.stats.free_rays;
            stats.skipped += part.stats.skipped;
            for end in part.unique_ends {
                if seen.insert(end) {
                    unique.push(end);
                }
            }
            for (v, r) in part.representative {
                representative.entry(v).or_insert(r);
            }
        }
        for (v, (qa, qb)) in representative {
            self.add_return(v, qa, qb);
        }
        let Some(qa) = to_fixed(origin, per_m) else {
            return Ok((stats, Vec::new()));
        };
        // The walks, each into per-thread frame flags, then OR-ed into the map.
        stats.unique_ends = unique.len();
        let window = BlockWindow::around(qa >> 4_i32, unique.iter().map(|u| u.0));
        // A few chunks per thread, so that a core shared with other work
        // does not hold the whole pass back.
        let per_chunk = unique
            .len()
            .div_ceil(4 * rayon::current_num_threads())
            .max(256);
        let flags = unique
            .par_chunks(per_chunk)
            .map(|rays| {
                let mut f = FrameFlags::new(window.clone());
                for &(v, hit) in rays {
                    let centre = v * FIXED_PER_VOXEL + IVec3::splat(FIXED_PER_VOXEL / 2);
                    f.walk(qa, centre, hit);
                }
                f
            })
            .reduce(|| FrameFlags::new(window.clone()), FrameFlags::merge);
        Ok((stats, self.add_flags(flags)))
    }

    /// ORs a frame's walk flags into the map's voxel words (creating the
    /// blocks they reach); returns those blocks, the frame's touched ones.
    fn add_flags(&mut self, flags: FrameFlags) -> Vec<IVec3> {
        let mut touched = Vec::with_capacity(flags.blocks.len());
        for (b, bits) in flags.blocks {
            let block = self
                .blocks
                .entry(b)
                .or_insert_with(|| Box::new([0; VOXELS_PER_BLOCK]));
            for (w, f) in block.iter_mut().zip(bits.iter()) {
                *w |= frame_bits(*f);
            }
            touched.push(b);
        }
        touched
    }

    /// The per-pixel part of a discretized frame for rays `first..` of `rays`.
    fn distinct_ends(&self, first: usize, rays: &[Vec4], origin: Vec3) -> Result<FramePart> {
        let mut part = FramePart::default();
        // Neighbouring pixels mostly end in the same voxel: a ray whose
        // (end voxel, kind) equals the previous ray's adds nothing to either
        // set (the earlier ray is already the voxel's representative), so
        // it skips the hashing.
        let mut previous = None;
        for (j, e) in rays.iter().enumerate() {
            let kind = e.w;
            if kind != RAY_HIT && kind != RAY_FREE {
                part.stats.skipped += 1;
                continue;
            }
            let (qa, qb) = self.checked_ray(first + j, origin, e.truncate())?;
            let hit = kind == RAY_HIT;
            if hit {
                part.stats.hits += 1;
            } else {
                part.stats.free_rays += 1;
            }
            let end = (qb >> 4_i32, hit);
            if previous == Some(end) {
                continue;
            }
            previous = Some(end);
            if part.seen.insert(end) {
                part.unique_ends.push(end);
            }
            if hit {
                part.representative.entry(end.0).or_insert((qa, qb));
            }
        }
        Ok(part)
    }

    /// Ray `i` in fixed point, or an error naming it when it leaves the map's range.
    fn checked_ray(&self, i: usize, origin: Vec3, end: Vec3) -> Result<(IVec3, IVec3)> {
        self.fixed_ray(origin, end).ok_or_else(|| {
            Error::invalid(
                format!("ray {i}"),
                format!("ray from {origin} to {end} leaves the map's range"),
            )
        })
    }

    /// Apply: one clamped log-odds update per flagged voxel of the
    /// `touched` blocks ("occupied wins").
    fn apply_frame(&mut self, touched: &[IVec3]) {
        let (l_hit, l_miss, l_min, l_max) = (
            self.config.l_hit(),
            self.config.l_miss(),
            self.config.l_min(),
            self.config.l_max(),
        );
        for b in touched {
            let block = self.blocks.get_mut(b).expect("touched blocks exist");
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
}

/// What one range of a frame's pixels contributes (discretize mode).
#[derive(Default)]
struct FramePart {
    stats: FrameStats,
    /// The distinct (end voxel, kind) pairs, in pixel order.
    unique_ends: Vec<(IVec3, bool)>,
    seen: HashSet<(IVec3, bool)>,
    /// The first ray of the range that ended in each voxel.
    representative: HashMap<IVec3, (IVec3, IVec3)>,
}

/// [`FrameFlags`]' bits for a voxel passed through and a voxel a return ended in.
const PASSED: u8 = 1;
const ENDED: u8 = 2;

/// The voxel word's frame bits of a [`FrameFlags`] byte.
fn frame_bits(f: u8) -> u32 {
    (if f & PASSED != 0 { VOXEL_FRAME_MISS } else { 0 })
        | (if f & ENDED != 0 { VOXEL_FRAME_HIT } else { 0 })
}

/// A dense table of block slots over the blocks a frame's walks can reach
/// (the box of the sensor's and the distinct ends' blocks), so that a walk
/// finds its block by indexing instead of hashing; `None` when the box is
/// too large to be worth it (then [`FrameFlags`] hashes).
#[derive(Clone)]
struct BlockWindow {
    min: IVec3,
    dims: IVec3,
    slots: Vec<u32>,
}

impl BlockWindow {
    /// At most this many blocks in a window (4 MiB of slots).
    const MAX_BLOCKS: i64 = 1 << 20;

    fn around(origin_voxel: IVec3, ends: impl Iterator<Item = IVec3>) -> Option<BlockWindow> {
        let o = block_of(origin_voxel);
        let (lo, hi) = ends.fold((o, o), |(lo, hi), v| {
            let b = block_of(v);
            (lo.min(b), hi.max(b))
        });
        let dims = hi - lo + IVec3::ONE;
        let n = dims.x as i64 * dims.y as i64 * dims.z as i64;
        (n <= Self::MAX_BLOCKS).then(|| BlockWindow {
            min: lo,
            dims,
            slots: vec![u32::MAX; n as usize],
        })
    }

    /// The slot entry of block `b`, which lies in the window (the walks
    /// between the sensor and the ends stay in their bounding box).
    fn slot(&mut self, b: IVec3) -> &mut u32 {
        let d = b - self.min;
        debug_assert!(d.cmpge(IVec3::ZERO).all() && d.cmplt(self.dims).all());
        let i = d.x as usize
            + self.dims.x as usize * (d.y as usize + self.dims.y as usize * d.z as usize);
        &mut self.slots[i]
    }
}

/// A frame's pass/end flags ([`PASSED`], [`ENDED`]) per block, gathered off
/// the map (so that walks can run on several threads) and then OR-ed into
/// it ([`CpuVoxelMap::add_flags`]).
struct FrameFlags {
    window: Option<BlockWindow>,
    /// Without a window: block → index into `blocks`.
    index: HashMap<IVec3, u32>,
    blocks: Vec<(IVec3, Box<[u8; VOXELS_PER_BLOCK]>)>,
}

impl FrameFlags {
    fn new(window: Option<BlockWindow>) -> FrameFlags {
        FrameFlags {
            window,
            index: HashMap::default(),
            blocks: Vec::new(),
        }
    }

    /// The index in `blocks` of block `b`, added when new.
    fn block(&mut self, b: IVec3) -> usize {
        let next = self.blocks.len() as u32;
        let slot = match &mut self.window {
            Some(w) => w.slot(b),
            None => self.index.entry(b).or_insert(u32::MAX),
        };
        if *slot == u32::MAX {
            *slot = next;
            self.blocks.push((b, Box::new([0; VOXELS_PER_BLOCK])));
        }
        *slot as usize
    }

    /// The flags of block `b`, added when new.
    fn block_flags(&mut self, b: IVec3) -> &mut [u8; VOXELS_PER_BLOCK] {
        let i = self.block(b);
        &mut self.blocks[i].1
    }

    /// Twin of `walk` in occupancy_raycast.wgsl: flags the voxels from `qa`
    /// to `qb` as passed, the last one as ended when `hit`.
    fn walk(&mut self, qa: IVec3, qb: IVec3, hit: bool) {
        let mut dda = Dda::new(qa, qb);
        let mut b = block_of(dda.v);
        // The current block's flags are held across steps (a byte store
        // could alias the block list, so a lookup per step would reload it).
        let mut flags = self.block_flags(b);
        while !dda.done() {
            flags[local_index(dda.v)] |= PASSED;
            dda.step();
            if block_of(dda.v) != b {
                b = block_of(dda.v);
                flags = self.block_flags(b);
            }
        }
        flags[local_index(dda.v)] |= if hit { ENDED } else { PASSED };
    }

    fn merge(mut self, other: FrameFlags) -> FrameFlags {
        if self.blocks.len() < other.blocks.len() {
            return other.merge(self);
        }
        for (b, bits) in other.blocks {
            let i = self.block(b);
            for (a, f) in self.blocks[i].1.iter_mut().zip(bits.iter()) {
                *a |= f;
            }
        }
        self
    }
}
