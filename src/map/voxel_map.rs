//! points → map on the GPU: the voxel-hashed occupancy map and point store
//! P̃, integrated frame by frame with `occupancy_raycast.wgsl` and
//! `voxel_hash.wgsl`, plus a CPU mirror ([`CpuVoxelMap`]) updated from the
//! blocks each frame touched, which the planners query. This file holds the
//! tables, their growth and the public entry points; the passes are in
//! `gpu_integrate.rs`, the mirror sync in `gpu_mirror.rs`.
//!
//! Per frame: (1) traverse rays, creating blocks and OR-ing per-frame flags;
//! (2) insert P̃ entries of hit voxels; if a table overflowed, grow it and
//! rerun its pass (both are idempotent); (3) apply one log-odds update per
//! flagged voxel; (4) accumulate returns into P̃; (5) copy the blocks and
//! points changed since the last sync back into the mirror — after every
//! frame by default, or only when [`GpuVoxelMap::sync_mirror`] is called
//! (`sync_each_frame = false`: many frames integrated between CPU reads).
//! Tables grow (double, by rehash) before a frame when their load exceeds
//! `max_load`; growth beyond `max_gpu_bytes` or the adapter's binding size is
//! an error, never silent loss.

use glam::{IVec3, Vec3, Vec4};

use super::config::MapConfig;
use super::gpu_integrate::{FrameBuffers, FrameRays, TableKind};
use super::hash_table::{GpuTable, ProbeStats, TableLimits, probe_stats};
use super::voxel::VOXELS_PER_BLOCK;
use super::voxel_map_cpu::CpuVoxelMap;
use crate::error::{Error, Result};
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::{GpuContext, shaders};
use crate::sensor::back_project::{BackProjector, DepthBatch};
use crate::sensor::depth::DepthImage;

/// Data words per point-store slot (see voxel_hash.wgsl).
pub use crate::gpu::constants::POINT_WORDS;

/// Bytes of the traversal passes' block-slot window around the sensor
/// (`WINDOW_BLOCKS`³ slot words, occupancy_raycast.wgsl).
const WINDOW_BYTES: u64 = (crate::gpu::constants::WINDOW_BLOCKS as u64).pow(3) * 4;

/// Memory and work counters of the GPU map. Tables never shrink, so the
/// slot counts are also the episode's peaks.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapStats {
    pub frames: u32,
    pub block_slots: u32,
    pub blocks_used: u32,
    pub point_slots: u32,
    pub points_used: u32,
    pub gpu_bytes: u64,
    pub grows: u32,
    pub reruns: u32,
    /// Distinct (end voxel, kind) rays cast in the last frame (discretize mode).
    pub last_unique_ends: u32,
    /// Storage bindings the block table's voxels are split over.
    #[serde(default)]
    pub block_shards: u32,
}

/// Why a table grew.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GrowthCause {
    /// Its load passed `max_load` at the end of the last frame.
    Load,
    /// A pass of the current frame found no free slot within `max_probes`.
    Overflow,
}

/// One table growth, recorded for diagnosis ([`GpuVoxelMap::growth_log`],
/// `map_growth.csv` of `scage explore`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TableGrowth {
    /// Frames integrated before it (1-based frame during which it happened for `Overflow`).
    pub frame: u32,
    /// `blocks` or `points`.
    pub table: &'static str,
    pub cause: GrowthCause,
    /// Slots before the growth (it doubles them).
    pub slots: u32,
    /// Used slots counted by the GPU at that moment.
    pub used: u32,
    /// Entries the CPU mirror holds (blocks; P̃ points with a return) as of its last sync.
    pub mirrored: u32,
    /// Probe statistics of the keys at that moment.
    pub probes: ProbeStats,
}

pub(super) struct MapKernels {
    pub(super) traverse: Kernel,
    pub(super) traverse_unique: Kernel,
    pub(super) apply: Kernel,
    pub(super) insert_points: Kernel,
    pub(super) insert_from_depth: Kernel,
    pub(super) accumulate_from_depth: Kernel,
    pub(super) accumulate_points: Kernel,
    pub(super) accumulate_unique: Kernel,
    pub(super) rehash: Kernel,
    pub(super) gather: Kernel,
}

/// The occupancy map and P̃ on the GPU, with its CPU mirror.
pub struct GpuVoxelMap {
    pub config: MapConfig,
    pub(super) blocks: GpuTable,
    pub(super) points: GpuTable,
    pub(super) params: wgpu::Buffer,
    pub(super) kernels: MapKernels,
    pub(super) back_project: BackProjector,
    pub(super) frame_id: u32,
    pub(super) stats: MapStats,
    /// Distinct ray ends of the current frame (discretize mode), 2 u32 each.
    pub(super) unique_ends: wgpu::Buffer,
    pub(super) unique_capacity: usize,
    /// The current frame's set of free-space ray ends (discretize mode;
    /// `point_insert.wgsl`), 2 key words per slot, at least `unique_capacity` slots.
    pub(super) free_ends: wgpu::Buffer,
    /// Block slots of the current traversal pass near the sensor (occupancy_raycast.wgsl).
    pub(super) window_slots: wgpu::Buffer,
    /// Exact copy of the GPU map as of the last mirror sync (after every
    /// frame unless `sync_each_frame` is false).
    pub mirror: CpuVoxelMap,
    /// Sync the mirror at the end of every integrated frame (default true).
    /// When false the mirror goes stale until [`GpuVoxelMap::sync_mirror`].
    pub sync_each_frame: bool,
    /// Blocks the last mirror sync changed (for incremental metrics).
    pub last_touched: Vec<IVec3>,
    /// Block slots changed since the last mirror sync (may repeat).
    pub(super) dirty_blocks: Vec<u32>,
    /// Point slots listed in the point table's touched list since the last sync.
    pub(super) dirty_points: u32,
    /// First frame id not yet in the mirror.
    pub(super) sync_frame: u32,
    /// Staging for the end-of-frame counters and touched-block list.
    pub(super) frame_readback: kernel::Readback,
    /// Back-projected ray ends of the frames being integrated.
    pub(super) ray_ends: kernel::Readback,
    /// Every growth since the last reset.
    pub(super) growth_log: Vec<TableGrowth>,
}

/// The block and point tables at their initial capacities.
fn empty_tables(ctx: &GpuContext, config: &MapConfig) -> Result<(GpuTable, GpuTable)> {
    let max_binding = ctx
        .max_storage_binding()
        .min(config.binding_limit_bytes.unwrap_or(u64::MAX));
    let blocks = GpuTable::new(
        ctx,
        "blocks",
        config.initial_blocks.next_power_of_two(),
        VOXELS_PER_BLOCK as u32,
        TableLimits {
            max_binding,
            max_shards: crate::gpu::constants::BLOCK_SHARDS,
        },
    )?;
    // P̃ entries are small (32 bytes): one binding holds millions.
    let points = GpuTable::new(
        ctx,
        "points",
        config.initial_points.next_power_of_two(),
        POINT_WORDS,
        TableLimits {
            max_binding,
            max_shards: 1,
        },
    )?;
    Ok((blocks, points))
}

impl GpuVoxelMap {
    pub fn new(ctx: &GpuContext, config: MapConfig) -> Result<Self> {
        config.validate()?;
        let k = |layout| Kernel::new(ctx, layout);
        let kernels = MapKernels {
            traverse: k(&shaders::TRAVERSE_RAYS)?,
            traverse_unique: k(&shaders::TRAVERSE_UNIQUE)?,
            apply: k(&shaders::APPLY_FRAME)?,
            insert_points: k(&shaders::INSERT_POINTS)?,
            insert_from_depth: k(&shaders::INSERT_FROM_DEPTH)?,
            accumulate_from_depth: k(&shaders::ACCUMULATE_FROM_DEPTH)?,
            accumulate_points: k(&shaders::ACCUMULATE_POINTS)?,
            accumulate_unique: k(&shaders::ACCUMULATE_UNIQUE)?,
            rehash: k(&shaders::REHASH)?,
            gather: k(&shaders::GATHER)?,
        };
        let (blocks, points) = empty_tables(ctx, &config)?;
        let map = Self {
            config,
            params: kernel::uniform_from(
                ctx,
                "map params",
                &config.to_gpu(blocks.capacity, points.capacity, 0, 0, 0),
            ),
            blocks,
            points,
            kernels,
            back_project: BackProjector::new(ctx)?,
            frame_id: 0,
            stats: MapStats::default(),
            unique_ends: kernel::storage_zeroed(ctx, "unique ray ends", 16)?,
            unique_capacity: 0,
            free_ends: kernel::storage_zeroed(ctx, "free ray ends", 16)?,
            window_slots: kernel::storage_zeroed(ctx, "block window", WINDOW_BYTES)?,
            last_touched: Vec::new(),
            sync_each_frame: true,
            dirty_blocks: Vec::new(),
            dirty_points: 0,
            sync_frame: 1,
            frame_readback: kernel::Readback::default(),
            ray_ends: kernel::Readback::default(),
            growth_log: Vec::new(),
            mirror: CpuVoxelMap::new(config)?,
        };
        map.check_memory(map.blocks.capacity, map.points.capacity)?;
        Ok(map)
    }

    /// Empties the map (fresh tables at the initial capacity), keeping the
    /// compiled kernels, so one map object can serve many episodes.
    pub fn reset(&mut self, ctx: &GpuContext) -> Result<()> {
        (self.blocks, self.points) = empty_tables(ctx, &self.config)?;
        self.frame_id = 0;
        self.stats = MapStats::default();
        self.mirror = CpuVoxelMap::new(self.config)?;
        self.last_touched.clear();
        self.dirty_blocks.clear();
        self.dirty_points = 0;
        self.sync_frame = 1;
        self.growth_log.clear();
        Ok(())
    }

    /// Runs every kernel once and empties the map again: llvmpipe compiles a
    /// pipeline at its first dispatch (tens to hundreds of ms), which would
    /// otherwise land in the first timed frame and the first table growth.
    pub fn warm_up(&mut self, ctx: &GpuContext, frame: &DepthImage) -> Result<()> {
        self.integrate_frames(ctx, std::slice::from_ref(frame), true)?;
        self.grow_blocks(ctx, GrowthCause::Load, 0)?;
        self.grow_points(ctx, GrowthCause::Load, 0)?;
        self.reset(ctx)
    }

    /// Buffers the block table's voxel words are split over now (1 unless
    /// the table exceeds the storage binding limit).
    pub fn block_shards(&self) -> u32 {
        self.blocks.capacity / self.blocks.slots_per_shard
    }

    /// Current counters (slots, use, bytes).
    pub fn stats(&self) -> MapStats {
        MapStats {
            block_slots: self.blocks.capacity,
            point_slots: self.points.capacity,
            block_shards: self.block_shards(),
            gpu_bytes: GpuTable::bytes_for(self.blocks.capacity, self.blocks.words_per_slot)
                + GpuTable::bytes_for(self.points.capacity, self.points.words_per_slot)
                + WINDOW_BYTES,
            ..self.stats
        }
    }

    pub(super) fn check_memory(&self, block_cap: u32, point_cap: u32) -> Result<()> {
        let bytes = GpuTable::bytes_for(block_cap, VOXELS_PER_BLOCK as u32)
            + GpuTable::bytes_for(point_cap, POINT_WORDS);
        if bytes > self.config.max_gpu_bytes {
            return Err(Error::gpu(
                "growing the voxel map",
                format!(
                    "{block_cap} block slots and {point_cap} point slots need {} MiB, over the {} MiB limit \
                     (map.max_gpu_bytes); use a coarser voxel size or a smaller scene",
                    bytes >> 20,
                    self.config.max_gpu_bytes >> 20
                ),
            ));
        }
        Ok(())
    }

    /// Every table growth since the last reset, oldest first.
    pub fn growth_log(&self) -> &[TableGrowth] {
        &self.growth_log
    }

    /// Probe statistics of the block and point tables now (reads their keys back; for diagnosis and tests).
    pub fn probe_stats(&self, ctx: &GpuContext) -> Result<[ProbeStats; 2]> {
        Ok([
            probe_stats(&self.blocks.read_keys(ctx)?),
            probe_stats(&self.points.read_keys(ctx)?),
        ])
    }

    /// Records a growth of `table` (`used` slots as the GPU counted them).
    fn log_growth(
        &mut self,
        ctx: &GpuContext,
        table: TableKind,
        cause: GrowthCause,
        used: u32,
    ) -> Result<()> {
        let (t, mirrored) = match table {
            TableKind::Blocks => (&self.blocks, self.mirror.block_count()),
            TableKind::Points => (&self.points, self.mirror.point_count()),
        };
        let probes: ProbeStats = probe_stats(&t.read_keys(ctx)?);
        self.growth_log.push(TableGrowth {
            frame: self.frame_id,
            table: t.label,
            cause,
            slots: t.capacity,
            used,
            mirrored: mirrored as u32,
            probes,
        });
        Ok(())
    }

    /// Growth moves slots: block slots waiting for the mirror sync are
    /// renumbered to their new slots.
    pub(super) fn grow_blocks(
        &mut self,
        ctx: &GpuContext,
        cause: GrowthCause,
        used: u32,
    ) -> Result<()> {
        self.log_growth(ctx, TableKind::Blocks, cause, used)?;
        let cap = self.blocks.capacity * 2;
        self.check_memory(cap, self.points.capacity)?;
        let (table, moved) =
            self.blocks
                .rehashed(ctx, &self.kernels.rehash, cap, self.config.max_probes)?;
        let moved = moved.expect("voxel blocks move by copy commands, which list their new slots");
        for s in &mut self.dirty_blocks {
            *s = moved[*s as usize];
        }
        self.blocks = table;
        self.stats.grows += 1;
        Ok(())
    }

    /// The point entries waiting for the mirror sync (listed on the GPU by
    /// old slot) are copied into the mirror first.
    pub(super) fn grow_points(
        &mut self,
        ctx: &GpuContext,
        cause: GrowthCause,
        used: u32,
    ) -> Result<()> {
        self.log_growth(ctx, TableKind::Points, cause, used)?;
        let cap = self.points.capacity * 2;
        self.check_memory(self.blocks.capacity, cap)?;
        self.sync_points(ctx)?;
        (self.points, _) =
            self.points
                .rehashed(ctx, &self.kernels.rehash, cap, self.config.max_probes)?;
        self.stats.grows += 1;
        Ok(())
    }

    /// Renders nothing: back-projects `frames` on the GPU and integrates them,
    /// one frame at a time. `no_return_is_free`: depth 0 carves free space up
    /// to the range (rendered frames) rather than being skipped (real sensors).
    pub fn integrate_frames(
        &mut self,
        ctx: &GpuContext,
        frames: &[DepthImage],
        no_return_is_free: bool,
    ) -> Result<()> {
        for f in frames {
            self.config.check_range(f.intrinsics.max_depth_m)?;
        }
        let origins: Vec<Vec3> = frames
            .iter()
            .map(|f| f.world_from_camera.w_axis.truncate())
            .collect();
        if self.config.discretize {
            // Back-projection runs inside the insert pass (map_from_depth.wgsl).
            let Some(batch) =
                self.back_project
                    .upload(ctx, frames, no_return_is_free, &mut self.ray_ends)?
            else {
                return Ok(());
            };
            return self.integrate_ends_buffer(ctx, &batch.ends, batch.len, &origins, Some(&batch));
        }
        let (ends, n) =
            self.back_project
                .run_into(ctx, frames, no_return_is_free, &mut self.ray_ends)?;
        if frames.is_empty() {
            return Ok(());
        }
        self.integrate_ends_buffer(ctx, &ends, n, &origins, None)
    }

    /// Integrates ray ends given on the CPU (`ends.len()` must be a multiple of `origins.len()`).
    pub fn integrate_ray_ends(
        &mut self,
        ctx: &GpuContext,
        ends: &[Vec4],
        origins: &[Vec3],
    ) -> Result<()> {
        if origins.is_empty() {
            return Ok(());
        }
        let raw: Vec<[f32; 4]> = ends.iter().map(|e| e.to_array()).collect();
        let buf = kernel::storage_from(ctx, "ray ends", &raw)?;
        self.integrate_ends_buffer(ctx, &buf, ends.len(), origins, None)
    }

    /// Integrates `n` ray ends in `ends`, frame by frame; with `depth`
    /// (discretized mode), the kernels back-project them from the depth batch
    /// themselves and `ends` is not used.
    fn integrate_ends_buffer(
        &mut self,
        ctx: &GpuContext,
        ends: &wgpu::Buffer,
        n: usize,
        origins: &[Vec3],
        depth: Option<&DepthBatch>,
    ) -> Result<()> {
        let per_frame = rays_per_frame(n, origins)?;
        let origin_buf = kernel::storage_from(
            ctx,
            "origins",
            &origins
                .iter()
                .map(|o| o.extend(0.0).to_array())
                .collect::<Vec<_>>(),
        )?;
        let bufs = FrameBuffers {
            ends,
            origins: &origin_buf,
            depth,
        };
        for f in 0..origins.len() {
            let rays = FrameRays {
                first: f * per_frame,
                end: (f + 1) * per_frame,
                per_frame,
            };
            self.integrate_one(ctx, bufs, rays)?;
        }
        Ok(())
    }

    /// The GPU buffers info-gain and query kernels read: (params, block
    /// keys, voxel shards; see shared/block_shards.wgsl).
    pub(crate) fn block_buffers(&self) -> (&wgpu::Buffer, &wgpu::Buffer, &[wgpu::Buffer]) {
        (&self.params, &self.blocks.keys, &self.blocks.data)
    }

    /// The parameter block for read-only kernels (no frame fields needed).
    pub(crate) fn read_params(&self) -> crate::gpu::types::GpuMapParams {
        self.config.to_gpu(
            self.blocks.capacity,
            self.points.capacity,
            self.frame_id,
            0,
            0,
        )
    }
}

/// Rays per frame of `n` ray ends seen from `origins` (one per frame, not
/// empty), or an error when they do not split evenly or an origin is not finite.
pub(super) fn rays_per_frame(n: usize, origins: &[Vec3]) -> Result<usize> {
    if !n.is_multiple_of(origins.len()) {
        return Err(Error::invalid(
            "ray ends",
            format!(
                "{n} ray ends do not split evenly into {} frames",
                origins.len()
            ),
        ));
    }
    if let Some(o) = origins.iter().find(|o| !o.is_finite()) {
        return Err(Error::invalid(
            "sensor origin",
            format!("{o} is not finite"),
        ));
    }
    Ok(n / origins.len())
}
