//! The voxel map on the CPU, split the way voxblox splits layer, integrator
//! and query utilities: this file is the store (blocks, P̃, states and
//! read access); `cpu_integrate` writes it (the reference twin of the GPU
//! map kernels: same integer DDA, same fixed-point log-odds, same per-frame
//! "occupied wins" rule, so both produce identical maps); `cpu_query`
//! answers planners' questions (through [`super::MapView`]) and lists
//! frontiers. The GPU map's mirror is one of these.

use rayon::prelude::*;
use rustc_hash::FxHashMap as HashMap;

use glam::{IVec3, Vec3};

use super::config::MapConfig;
use super::voxel::{
    FIXED_PER_VOXEL, VOXEL_OBSERVED, VOXELS_PER_BLOCK, VoxelState, block_of, local_index, to_fixed,
    voxel_of_local, voxel_state,
};
use crate::error::Result;

/// One entry of the point store P̃ (integer sums, order independent).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PointEntry {
    /// Sum of the returns' offsets inside the voxel, fixed units (0..16 each).
    pub offset_sum: [u32; 3],
    /// Number of returns that ended in the voxel.
    pub count: u32,
    /// Sum of the sensor origins relative to the voxel's corner, fixed units.
    pub origin_sum: [i32; 3],
}

impl PointEntry {
    /// Mean of the returns in voxel `v` (edge `voxel_size_m`), world frame,
    /// metres; only meaningful when `count > 0`.
    pub fn mean_return(&self, v: IVec3, voxel_size_m: f32) -> Vec3 {
        let n = self.count.max(1) as f32;
        let off = Vec3::new(
            self.offset_sum[0] as f32,
            self.offset_sum[1] as f32,
            self.offset_sum[2] as f32,
        );
        // +0.5: centre of the fixed-point cell the returns fell in.
        v.as_vec3() * voxel_size_m + (off / n + 0.5) * (voxel_size_m / FIXED_PER_VOXEL as f32)
    }
}

/// A point of P̃: the mean return in one voxel.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SurfacePoint {
    pub voxel: IVec3,
    /// Mean of the returns in the voxel, world frame, metres.
    pub position: Vec3,
    /// Mean sensor position the returns were seen from, metres.
    pub seen_from: Vec3,
    /// Number of returns (observations).
    pub count: u32,
}

impl SurfacePoint {
    /// Unit direction from the point toward where it was seen from.
    pub fn view_dir(&self) -> Vec3 {
        view_dir(self.position, self.seen_from)
    }
}

/// Unit direction from a point at `position` toward `seen_from` (zero when
/// they coincide).
pub fn view_dir(position: Vec3, seen_from: Vec3) -> Vec3 {
    (seen_from - position).normalize_or_zero()
}

/// Counts of one integrated frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameStats {
    pub rays: usize,
    pub hits: usize,
    pub free_rays: usize,
    pub skipped: usize,
    /// Distinct (end voxel, kind) rays cast (discretize mode; 0 otherwise).
    pub unique_ends: usize,
}

/// The voxel map: 8³-voxel blocks and the point store, keyed by coordinates.
#[derive(Clone, Debug)]
pub struct CpuVoxelMap {
    pub config: MapConfig,
    pub(super) blocks: HashMap<IVec3, Box<[u32; VOXELS_PER_BLOCK]>>,
    pub(super) points: HashMap<IVec3, PointEntry>,
    /// Frames integrated so far.
    pub frames: u32,
}

impl CpuVoxelMap {
    pub fn new(config: MapConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            blocks: HashMap::default(),
            points: HashMap::default(),
            frames: 0,
        })
    }

    /// Voxel edge, metres.
    pub fn voxel_size(&self) -> f32 {
        self.config.voxel_size_m
    }

    /// Centre of voxel `v`, metres.
    pub fn voxel_center(&self, v: IVec3) -> Vec3 {
        (v.as_vec3() + 0.5) * self.config.voxel_size_m
    }

    /// Voxel containing `p` (`None` outside the representable range).
    pub fn voxel_at(&self, p: Vec3) -> Option<IVec3> {
        to_fixed(p, self.config.fixed_per_m()).map(|q| q >> 4_i32)
    }

    /// The word of voxel `v` (0 = unknown).
    pub fn voxel_word(&self, v: IVec3) -> u32 {
        self.blocks
            .get(&block_of(v))
            .map_or(0, |b| b[local_index(v)])
    }

    pub fn state(&self, v: IVec3) -> VoxelState {
        voxel_state(self.voxel_word(v), self.config.l_occ())
    }

    /// State of the voxel containing `p` (unknown outside the range).
    pub fn state_at(&self, p: Vec3) -> VoxelState {
        self.voxel_at(p)
            .map_or(VoxelState::Unknown, |v| self.state(v))
    }

    /// Every observed voxel with its state, sorted by coordinate.
    pub fn observed_voxels(&self) -> Vec<(IVec3, VoxelState)> {
        let l_occ = self.config.l_occ();
        let mut out: Vec<(IVec3, VoxelState)> = self
            .blocks
            .iter()
            .flat_map(|(b, words)| {
                words
                    .iter()
                    .enumerate()
                    .filter(|(_, w)| **w & VOXEL_OBSERVED != 0)
                    .map(move |(i, &w)| (voxel_of_local(*b, i), voxel_state(w, l_occ)))
            })
            .collect();
        out.sort_by_key(|(v, _)| (v.z, v.y, v.x));
        out
    }

    /// (free, occupied) voxel counts.
    pub fn counts(&self) -> (usize, usize) {
        let l_occ = self.config.l_occ();
        let mut free = 0;
        let mut occ = 0;
        for b in self.blocks.values() {
            for &w in b.iter() {
                match voxel_state(w, l_occ) {
                    VoxelState::Free => free += 1,
                    VoxelState::Occupied => occ += 1,
                    VoxelState::Unknown => {}
                }
            }
        }
        (free, occ)
    }

    /// P̃: one mean point per voxel that ended a ray, sorted by voxel.
    pub fn surface_points(&self) -> Vec<SurfacePoint> {
        let s = self.config.voxel_size_m;
        let mut out: Vec<SurfacePoint> = self
            .points
            .iter()
            .filter(|(_, p)| p.count > 0)
            .map(|(v, p)| {
                let n = p.count as f32;
                let corner = v.as_vec3() * s;
                let org = Vec3::new(
                    p.origin_sum[0] as f32,
                    p.origin_sum[1] as f32,
                    p.origin_sum[2] as f32,
                );
                let unit = s / FIXED_PER_VOXEL as f32;
                SurfacePoint {
                    voxel: *v,
                    position: p.mean_return(*v, s),
                    // +0.5: centre of the fixed-point cell the origins fell in.
                    seen_from: corner + (org / n + 0.5) * unit,
                    count: p.count,
                }
            })
            .collect();
        out.sort_by_key(|p| (p.voxel.z, p.voxel.y, p.voxel.x));
        out
    }

    /// Every allocated block and its raw voxel words (for twin comparisons
    /// and exporters; planners use [`super::MapView`]).
    pub fn block_words(&self) -> impl Iterator<Item = (IVec3, &[u32; VOXELS_PER_BLOCK])> {
        self.blocks.iter().map(|(k, w)| (*k, &**w))
    }

    /// The raw words of block `key`, if allocated.
    pub fn words_of_block(&self, key: IVec3) -> Option<&[u32; VOXELS_PER_BLOCK]> {
        self.blocks.get(&key).map(|w| &**w)
    }

    /// Allocated blocks.
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    /// Every P̃ entry (raw sums) by voxel.
    pub fn point_entries(&self) -> impl Iterator<Item = (IVec3, &PointEntry)> {
        self.points.iter().map(|(k, p)| (*k, p))
    }

    /// P̃ entries held.
    pub fn point_count(&self) -> usize {
        self.points.len()
    }

    /// Calls `visit` for every observed voxel with `z_range.0 <= z < z_range.1`
    /// and its state, block by block in hash order (unsorted; see
    /// [`Self::observed_voxels`] for the sorted list). Blocks wholly outside
    /// the height range are skipped.
    pub fn visit_observed(&self, z_range: (i32, i32), visit: &mut dyn FnMut(IVec3, VoxelState)) {
        let l_occ = self.config.l_occ();
        let (z0, z1) = z_range;
        for (b, words) in &self.blocks {
            let (bz0, bz1) = (b.z * 8, b.z * 8 + 8);
            if bz1 <= z0 || bz0 >= z1 {
                continue;
            }
            for (i, &w) in words.iter().enumerate() {
                if w & VOXEL_OBSERVED == 0 {
                    continue;
                }
                let v = voxel_of_local(*b, i);
                if (z0..z1).contains(&v.z) {
                    visit(v, voxel_state(w, l_occ));
                }
            }
        }
    }

    /// The strongest state (unknown < free < occupied, as `u8`) of each
    /// voxel column of the `size.0 × size.1` rectangle whose first column
    /// is `lo` (x, y voxel units), over heights `z_range` (half-open):
    /// index `(y - lo.1) · size.0 + (x - lo.0)`. What a top-down picture
    /// shows; blocks are visited on the rayon pool, each pass keeping a
    /// maximum per column, so the result does not depend on the order.
    pub fn column_states(&self, lo: (i32, i32), size: (u32, u32), z_range: (i32, i32)) -> Vec<u8> {
        let (w, h) = (size.0 as i32, size.1 as i32);
        let (z0, z1) = z_range;
        let cells = size.0 as usize * size.1 as usize;
        let blocks: Vec<(&IVec3, &Box<[u32; VOXELS_PER_BLOCK]>)> = self
            .blocks
            .iter()
            .filter(|(b, _)| {
                let (x0, y0, zb) = (b.x * 8 - lo.0, b.y * 8 - lo.1, b.z * 8);
                zb + 8 > z0 && zb < z1 && x0 + 8 > 0 && x0 < w && y0 + 8 > 0 && y0 < h
            })
            .collect();
        let l_occ = self.config.l_occ();
        let per_chunk = blocks
            .len()
            .div_ceil(4 * rayon::current_num_threads())
            .max(64);
        blocks
            .par_chunks(per_chunk)
            .map(|chunk| {
                let mut state = vec![0u8; cells];
                for (b, words) in chunk {
                    for (i, &word) in words.iter().enumerate() {
                        if word & VOXEL_OBSERVED == 0 {
                            continue;
                        }
                        let v = voxel_of_local(**b, i);
                        let (x, y) = (v.x - lo.0, v.y - lo.1);
                        if v.z < z0 || v.z >= z1 || x < 0 || y < 0 || x >= w || y >= h {
                            continue;
                        }
                        let cell = &mut state[(y * w + x) as usize];
                        *cell = (*cell).max(voxel_state(word, l_occ) as u8);
                    }
                }
                state
            })
            .reduce_with(|mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x = (*x).max(y);
                }
                a
            })
            .unwrap_or_else(|| vec![0u8; cells])
    }

    /// Calls `visit` for each observed voxel of block `block`.
    pub fn visit_observed_in_block(&self, block: IVec3, visit: &mut dyn FnMut(IVec3)) {
        let Some(words) = self.blocks.get(&block) else {
            return;
        };
        for (i, w) in words.iter().enumerate() {
            if w & VOXEL_OBSERVED != 0 {
                visit(voxel_of_local(block, i));
            }
        }
    }

    /// The inclusive voxel range of all allocated blocks (`None` when empty).
    pub fn allocated_voxel_range(&self) -> Option<(IVec3, IVec3)> {
        let mut keys = self.blocks.keys();
        let first = *keys.next()?;
        let (lo, hi) = keys.fold((first, first), |(lo, hi), b| (lo.min(*b), hi.max(*b)));
        Some((lo * 8, hi * 8 + IVec3::splat(7)))
    }

    /// Mirror sync (GPU map → this map): replaces block `key`'s voxel words.
    pub(super) fn copy_block_words(&mut self, key: IVec3, words: &[u32]) {
        self.blocks
            .entry(key)
            .or_insert_with(|| Box::new([0u32; VOXELS_PER_BLOCK]))
            .copy_from_slice(words);
    }

    /// Mirror sync: replaces the P̃ entry of voxel `v`.
    pub(super) fn set_point(&mut self, v: IVec3, entry: PointEntry) {
        self.points.insert(v, entry);
    }
}
