//! The voxel map on the CPU: the reference twin of the GPU map kernels
//! (`occupancy_raycast.wgsl`, `voxel_hash.wgsl`) and the
//! mirror the planners query. Same integer DDA, same fixed-point log-odds,
//! same per-frame "occupied wins" rule, so both produce identical maps.

use rustc_hash::{FxHashMap as HashMap, FxHashSet as HashSet};

use glam::{IVec3, Vec3, Vec4};

use super::config::{MAX_RAY_VOXELS, MapConfig};
use super::dda::Dda;
use super::voxel::{
    FIXED_PER_VOXEL, VOXEL_FRAME_HIT, VOXEL_FRAME_MISS, VOXEL_OBSERVED, VOXELS_PER_BLOCK,
    VoxelState, block_of, local_index, observed_word, to_fixed, voxel_logodds, voxel_of_local,
    voxel_state,
};
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::sensor::back_project::{RAY_FREE, RAY_HIT};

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
        (self.seen_from - self.position).normalize_or_zero()
    }
}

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

/// Counts of one integrated frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameStats {
    pub rays: usize,
    pub hits: usize,
    pub free_rays: usize,
    pub skipped: usize,
}

/// The voxel map: 8³-voxel blocks and the point store, keyed by coordinates.
#[derive(Clone, Debug)]
pub struct CpuVoxelMap {
    pub config: MapConfig,
    blocks: HashMap<IVec3, Box<[u32; VOXELS_PER_BLOCK]>>,
    points: HashMap<IVec3, PointEntry>,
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
                let off = Vec3::new(
                    p.offset_sum[0] as f32,
                    p.offset_sum[1] as f32,
                    p.offset_sum[2] as f32,
                );
                let org = Vec3::new(
                    p.origin_sum[0] as f32,
                    p.origin_sum[1] as f32,
                    p.origin_sum[2] as f32,
                );
                let unit = s / FIXED_PER_VOXEL as f32;
                SurfacePoint {
                    voxel: *v,
                    // +0.5: centre of the fixed-point cell the returns fell in.
                    position: corner + (off / n + 0.5) * unit,
                    seen_from: corner + (org / n + 0.5) * unit,
                    count: p.count,
                }
            })
            .collect();
        out.sort_by_key(|p| (p.voxel.z, p.voxel.y, p.voxel.x));
        out
    }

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
        const N6: [IVec3; 6] = [
            IVec3::X,
            IVec3::NEG_X,
            IVec3::Y,
            IVec3::NEG_Y,
            IVec3::Z,
            IVec3::NEG_Z,
        ];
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
