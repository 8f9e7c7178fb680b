//! points → map on the GPU: the voxel-hashed occupancy map and point store
//! P̃, integrated frame by frame with `occupancy_raycast.wgsl` and
//! `voxel_hash.wgsl`, plus a CPU mirror ([`CpuVoxelMap`]) updated from the
//! blocks each frame touched, which the planners query.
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
use super::hash_table::{self, GpuTable, OUT_OF_RANGE, OVERFLOW, TOUCHED, UNIQUE_ENDS, USED};
use super::voxel::{VOXELS_PER_BLOCK, unpack_key};
use super::voxel_map_cpu::{CpuVoxelMap, PointEntry};
use crate::error::{Error, Result};
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::{GpuContext, shaders};
use crate::sensor::back_project::{BackProjector, DepthBatch};
use crate::sensor::depth::DepthImage;

/// Image rows each map_from_depth.wgsl invocation walks.
use crate::gpu::constants::COLUMN_RUN;
/// Data words per point-store slot (see voxel_hash.wgsl).
pub use crate::gpu::constants::POINT_WORDS;

/// Bytes of the traversal passes' block-slot window around the sensor
/// (`WINDOW_BLOCKS`³ slot words, occupancy_raycast.wgsl).
const WINDOW_BYTES: u64 = (crate::gpu::constants::WINDOW_BLOCKS as u64).pow(3) * 4;

/// Memory and work counters of the GPU map.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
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
}

/// The rays of one frame within a multi-frame batch: indices `first..end`
/// (for a distinct-end pass, `end` is the number of distinct ends), with
/// `per_frame` rays per frame of the batch.
#[derive(Clone, Copy, Debug)]
struct FrameRays {
    first: usize,
    end: usize,
    per_frame: usize,
}

impl FrameRays {
    fn count(&self) -> usize {
        self.end - self.first
    }
}

/// The per-batch buffers a frame's passes bind: ray ends and sensor origins,
/// or (discretized mode from depth) the depth batch the kernels back-project.
#[derive(Clone, Copy)]
struct FrameBuffers<'b> {
    ends: &'b wgpu::Buffer,
    origins: &'b wgpu::Buffer,
    depth: Option<&'b DepthBatch>,
}

/// Which table a growing pass writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TableKind {
    Blocks,
    Points,
}

/// The block-table passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BlockPass {
    /// Every ray of the frame.
    Traverse,
    /// One ray per distinct end (discretized mode).
    TraverseUnique,
    /// The per-frame log-odds update of the touched blocks.
    Apply,
}

/// The point-store passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PointPass {
    /// P̃ entries (and, discretized, the frame's distinct ends).
    Insert,
    /// The return sums of every ray.
    Accumulate,
    /// The return sums of each distinct end's representative.
    AccumulateUnique,
}

struct MapKernels {
    traverse: Kernel,
    traverse_unique: Kernel,
    apply: Kernel,
    insert_points: Kernel,
    insert_from_depth: Kernel,
    accumulate_from_depth: Kernel,
    accumulate_points: Kernel,
    accumulate_unique: Kernel,
    rehash: Kernel,
    gather: Kernel,
}

/// The occupancy map and P̃ on the GPU, with its CPU mirror.
pub struct GpuVoxelMap {
    pub config: MapConfig,
    blocks: GpuTable,
    points: GpuTable,
    params: wgpu::Buffer,
    kernels: MapKernels,
    back_project: BackProjector,
    frame_id: u32,
    stats: MapStats,
    /// Distinct ray ends of the current frame (discretize mode), 2 u32 each.
    unique_ends: wgpu::Buffer,
    unique_capacity: usize,
    /// Block slots of the current traversal pass near the sensor (occupancy_raycast.wgsl).
    window_slots: wgpu::Buffer,
    /// Exact copy of the GPU map as of the last mirror sync (after every
    /// frame unless `sync_each_frame` is false).
    pub mirror: CpuVoxelMap,
    /// Sync the mirror at the end of every integrated frame (default true).
    /// When false the mirror goes stale until [`GpuVoxelMap::sync_mirror`].
    pub sync_each_frame: bool,
    /// Blocks the last mirror sync changed (for incremental metrics).
    pub last_touched: Vec<IVec3>,
    /// Block slots changed since the last mirror sync (may repeat).
    dirty_blocks: Vec<u32>,
    /// Point slots listed in the point table's touched list since the last sync.
    dirty_points: u32,
    /// First frame id not yet in the mirror.
    sync_frame: u32,
    /// Staging for the end-of-frame counters and touched-block list.
    frame_readback: kernel::Readback,
    /// Back-projected ray ends of the frames being integrated.
    ray_ends: kernel::Readback,
}

/// The block and point tables at their initial capacities.
fn empty_tables(ctx: &GpuContext, config: &MapConfig) -> Result<(GpuTable, GpuTable)> {
    let blocks = GpuTable::new(
        ctx,
        "blocks",
        config.initial_blocks.next_power_of_two(),
        VOXELS_PER_BLOCK as u32,
    )?;
    let points = GpuTable::new(
        ctx,
        "points",
        config.initial_points.next_power_of_two(),
        POINT_WORDS,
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
            window_slots: kernel::storage_zeroed(ctx, "block window", WINDOW_BYTES)?,
            last_touched: Vec::new(),
            sync_each_frame: true,
            dirty_blocks: Vec::new(),
            dirty_points: 0,
            sync_frame: 1,
            frame_readback: kernel::Readback::default(),
            ray_ends: kernel::Readback::default(),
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
        Ok(())
    }

    /// Runs every kernel once and empties the map again: llvmpipe compiles a
    /// pipeline at its first dispatch (tens to hundreds of ms), which would
    /// otherwise land in the first timed frame and the first table growth.
    pub fn warm_up(&mut self, ctx: &GpuContext, frame: &DepthImage) -> Result<()> {
        self.integrate_frames(ctx, std::slice::from_ref(frame), true)?;
        self.grow_blocks(ctx)?;
        self.grow_points(ctx)?;
        self.reset(ctx)
    }

    /// Current counters (slots, use, bytes).
    pub fn stats(&self) -> MapStats {
        MapStats {
            block_slots: self.blocks.capacity,
            point_slots: self.points.capacity,
            gpu_bytes: GpuTable::bytes_for(self.blocks.capacity, self.blocks.words_per_slot)
                + GpuTable::bytes_for(self.points.capacity, self.points.words_per_slot)
                + WINDOW_BYTES,
            ..self.stats
        }
    }

    fn check_memory(&self, block_cap: u32, point_cap: u32) -> Result<()> {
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

    /// Growth moves slots: block slots waiting for the mirror sync are
    /// renumbered to their new slots.
    fn grow_blocks(&mut self, ctx: &GpuContext) -> Result<()> {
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
    fn grow_points(&mut self, ctx: &GpuContext) -> Result<()> {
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
        let per_frame = n / origins.len();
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

    fn write_params(&self, ctx: &GpuContext, rays: FrameRays) {
        let mut p = self.config.to_gpu(
            self.blocks.capacity,
            self.points.capacity,
            self.frame_id,
            rays.end as u32,
            (rays.first / rays.per_frame) as u32,
        );
        p.first_ray = rays.first as u32;
        p.sync_frame = self.sync_frame;
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
    }

    /// Records and submits a block-table kernel (occupancy_raycast.wgsl,
    /// occupancy_update.wgsl) over `groups`: the table's standard bindings,
    /// the unique-ends list and the slot window, which a traversal pass
    /// (a frame, or its rerun after growth) starts with empty.
    fn dispatch_blocks(
        &self,
        ctx: &GpuContext,
        pass: BlockPass,
        bufs: FrameBuffers,
        groups: [u32; 3],
    ) {
        let (kernel, clear_window) = match pass {
            BlockPass::Traverse => (&self.kernels.traverse, true),
            BlockPass::TraverseUnique => (&self.kernels.traverse_unique, true),
            BlockPass::Apply => (&self.kernels.apply, false),
        };
        let t = &self.blocks;
        let mut enc = kernel::encoder(ctx, kernel.name);
        if clear_window {
            enc.clear_buffer(&self.window_slots, 0, None);
        }
        let buffers = [
            &self.params,
            bufs.ends,
            bufs.origins,
            &t.keys,
            &t.data,
            &t.stamps,
            &t.touched,
            &t.counters,
            &self.unique_ends,
            &self.window_slots,
        ];
        kernel.record(ctx, &mut enc, &buffers, groups);
        ctx.queue.submit([enc.finish()]);
    }

    /// Records and submits a point-store kernel over `groups`: from ray ends
    /// (voxel_hash.wgsl) or, with a depth batch, back-projecting in place
    /// (map_from_depth.wgsl).
    fn dispatch_points(
        &self,
        ctx: &GpuContext,
        pass: PointPass,
        bufs: FrameBuffers,
        groups: [u32; 3],
    ) {
        let t = &self.points;
        let kernel = match (pass, bufs.depth) {
            (PointPass::Insert, None) => &self.kernels.insert_points,
            (PointPass::Insert, Some(_)) => &self.kernels.insert_from_depth,
            (PointPass::Accumulate, None) => &self.kernels.accumulate_points,
            (PointPass::AccumulateUnique, None) => &self.kernels.accumulate_unique,
            // Depth batches come only in discretized mode, which accumulates
            // each distinct end's representative.
            (PointPass::AccumulateUnique | PointPass::Accumulate, Some(_)) => {
                &self.kernels.accumulate_from_depth
            }
        };
        let mut enc = kernel::encoder(ctx, kernel.name);
        let mut buffers = vec![
            &self.params,
            bufs.depth.map_or(bufs.ends, |b| &b.ends),
            bufs.origins,
            &t.keys,
            &t.data,
            &t.stamps,
            &t.touched,
            &t.counters,
            &t.end_stamps,
            &self.unique_ends,
        ];
        if let Some(batch) = bufs.depth {
            buffers.extend([&batch.camera, &batch.poses, &batch.depth, &batch.params]);
        }
        kernel.record(ctx, &mut enc, &buffers, groups);
        ctx.queue.submit([enc.finish()]);
    }

    /// Runs a pass over `table`, growing the table and rerunning until
    /// nothing overflows; returns the table's counters.
    fn run_growing(
        &mut self,
        ctx: &GpuContext,
        table: TableKind,
        rays: FrameRays,
        run: impl Fn(&Self),
    ) -> Result<[u32; hash_table::COUNTERS]> {
        loop {
            self.write_params(ctx, rays);
            match table {
                TableKind::Blocks => self
                    .blocks
                    .reset_counters(ctx, TOUCHED..hash_table::COUNTERS),
                // The point table's touched list runs from one mirror sync to the next.
                TableKind::Points => self
                    .points
                    .reset_counters(ctx, OVERFLOW..hash_table::COUNTERS),
            }
            run(self);
            let c = match table {
                TableKind::Blocks => &self.blocks,
                TableKind::Points => &self.points,
            }
            .read_counters(ctx)?;
            if c[OUT_OF_RANGE] > 0 {
                return Err(Error::invalid(
                    "ray ends",
                    format!(
                        "{} rays leave the map's representable range or exceed its ray length",
                        c[OUT_OF_RANGE]
                    ),
                ));
            }
            if c[OVERFLOW] == 0 {
                return Ok(c);
            }
            match table {
                TableKind::Blocks => self.grow_blocks(ctx)?,
                TableKind::Points => self.grow_points(ctx)?,
            }
            self.stats.reruns += 1;
        }
    }

    /// Integrates one frame: rays `rays` of `bufs`.
    fn integrate_one(
        &mut self,
        ctx: &GpuContext,
        bufs: FrameBuffers,
        rays: FrameRays,
    ) -> Result<()> {
        self.make_room(ctx, rays.per_frame)?;
        self.frame_id += 1;
        let (block_counts, point_counts) = self.cast_rays(ctx, bufs, rays)?;
        // Once per frame: the log-odds update and the P̃ sums.
        self.write_params(ctx, rays);
        self.dispatch_blocks(
            ctx,
            BlockPass::Apply,
            bufs,
            hash_table::grid_2d(block_counts[TOUCHED]),
        );
        if self.config.discretize {
            // With depth, the representatives' ends are back-projected again.
            let groups = hash_table::grid_2d(point_counts[UNIQUE_ENDS].div_ceil(64));
            self.dispatch_points(ctx, PointPass::AccumulateUnique, bufs, groups);
        } else {
            let groups = hash_table::grid_2d((rays.count() as u32).div_ceil(64));
            self.dispatch_points(ctx, PointPass::Accumulate, bufs, groups);
        }
        self.finish_frame(ctx, block_counts, point_counts)
    }

    /// Grows the tables before a frame when they are too full to probe well
    /// (use counts as of the end of the last frame), and the unique-ends list
    /// to hold a frame of `per_frame` rays.
    fn make_room(&mut self, ctx: &GpuContext, per_frame: usize) -> Result<()> {
        let max_load = self.config.max_load as f64;
        if self.stats.blocks_used as f64 > max_load * self.blocks.capacity as f64 {
            self.grow_blocks(ctx)?;
        }
        if self.stats.points_used as f64 > max_load * self.points.capacity as f64 {
            self.grow_points(ctx)?;
        }
        if self.config.discretize && self.unique_capacity < 2 * per_frame {
            self.unique_capacity = 2 * per_frame;
            self.unique_ends =
                kernel::storage_zeroed(ctx, "unique ray ends", self.unique_capacity as u64 * 16)?;
        }
        Ok(())
    }

    /// The idempotent passes of a frame, each rerun after growth until nothing
    /// overflows: P̃ entries and ray traversal. Returns the block and point
    /// tables' counters.
    fn cast_rays(
        &mut self,
        ctx: &GpuContext,
        bufs: FrameBuffers,
        rays: FrameRays,
    ) -> Result<([u32; hash_table::COUNTERS], [u32; hash_table::COUNTERS])> {
        let ray_groups = hash_table::grid_2d((rays.count() as u32).div_ceil(64));
        // insert_points runs 256 rays per workgroup (fewer, larger workgroups
        // cost llvmpipe less per pixel); map_from_depth one column run per invocation.
        let insert_groups = match bufs.depth {
            Some(batch) => [
                batch.width.div_ceil(64),
                batch.height.div_ceil(COLUMN_RUN),
                1,
            ],
            None => hash_table::grid_2d((rays.count() as u32).div_ceil(256)),
        };
        let insert = |m: &Self| m.dispatch_points(ctx, PointPass::Insert, bufs, insert_groups);
        if self.config.discretize {
            // P̃ entries first: they list the frame's distinct ray ends ...
            let points = self.run_growing(ctx, TableKind::Points, rays, insert)?;
            // ... which are then cast once each (the pass's ray count).
            let unique = points[UNIQUE_ENDS];
            let distinct = FrameRays {
                end: unique as usize,
                ..rays
            };
            let blocks = self.run_growing(ctx, TableKind::Blocks, distinct, |m| {
                let groups = hash_table::grid_2d(unique.div_ceil(64));
                m.dispatch_blocks(ctx, BlockPass::TraverseUnique, bufs, groups)
            })?;
            self.stats.last_unique_ends = unique;
            Ok((blocks, points))
        } else {
            let blocks = self.run_growing(ctx, TableKind::Blocks, rays, |m| {
                m.dispatch_blocks(ctx, BlockPass::Traverse, bufs, ray_groups)
            })?;
            let points = self.run_growing(ctx, TableKind::Points, rays, insert)?;
            Ok((blocks, points))
        }
    }

    /// One readback at the end of a frame (the point counters and the slots
    /// of the blocks touched), then the counters and the optional mirror sync.
    fn finish_frame(
        &mut self,
        ctx: &GpuContext,
        block_counts: [u32; hash_table::COUNTERS],
        point_counts: [u32; hash_table::COUNTERS],
    ) -> Result<()> {
        let n_blocks = block_counts[TOUCHED] as usize;
        let counter_bytes = (hash_table::COUNTERS * 4) as u64;
        let staging = self
            .frame_readback
            .staging(ctx, counter_bytes + n_blocks as u64 * 4)
            .clone();
        let mut enc = kernel::encoder(ctx, "frame readback");
        enc.copy_buffer_to_buffer(&self.points.counters, 0, &staging, 0, counter_bytes);
        if n_blocks > 0 {
            enc.copy_buffer_to_buffer(
                &self.blocks.touched,
                0,
                &staging,
                counter_bytes,
                n_blocks as u64 * 4,
            );
        }
        let dirty = &mut self.dirty_blocks;
        let after = self.frame_readback.submit_and_map_with(
            ctx,
            enc,
            hash_table::COUNTERS + n_blocks,
            |w: &[u32]| {
                let (c, s) = w.split_at(hash_table::COUNTERS);
                dirty.extend_from_slice(s);
                <[u32; hash_table::COUNTERS]>::try_from(c).expect("counters")
            },
        )?;
        if after[OVERFLOW] != 0 {
            return Err(Error::gpu(
                "accumulating the point store",
                "an inserted point was not found",
            ));
        }
        self.dirty_points = after[TOUCHED];
        self.stats.frames += 1;
        self.stats.blocks_used = block_counts[USED];
        self.stats.points_used = point_counts[USED];
        if self.sync_each_frame {
            self.sync_mirror(ctx)?;
        }
        Ok(())
    }

    /// Brings [`GpuVoxelMap::mirror`] up to date: copies the blocks and
    /// point-store entries changed since the last sync (each once) and lists
    /// the blocks in `last_touched`. A no-op when nothing changed.
    pub fn sync_mirror(&mut self, ctx: &GpuContext) -> Result<()> {
        if self.dirty_blocks.is_empty() && self.dirty_points == 0 {
            self.mirror.frames = self.stats.frames;
            return Ok(());
        }
        let mut slots = std::mem::take(&mut self.dirty_blocks);
        slots.sort_unstable();
        slots.dedup();
        let (mirror, touched) = (&mut self.mirror, &mut self.last_touched);
        touched.clear();
        self.blocks.read_slots(ctx, &slots, |keys, data| {
            for (i, &slot) in slots.iter().enumerate() {
                let s = slot as usize;
                let b = unpack_key([keys[2 * s], keys[2 * s + 1]]);
                touched.push(b);
                mirror.copy_block_words(b, &data[i * VOXELS_PER_BLOCK..(i + 1) * VOXELS_PER_BLOCK]);
            }
        })?;
        self.dirty_blocks = slots;
        self.dirty_blocks.clear();
        self.sync_points(ctx)?;
        self.mirror.frames = self.stats.frames;
        Ok(())
    }

    /// The point-store part of [`GpuVoxelMap::sync_mirror`].
    fn sync_points(&mut self, ctx: &GpuContext) -> Result<()> {
        let stride = POINT_WORDS as usize + 2;
        let mirror = &mut self.mirror;
        self.points
            .gather_touched(ctx, &self.kernels.gather, self.dirty_points, |gathered| {
                for rec in gathered.chunks_exact(stride) {
                    let v: IVec3 = unpack_key([rec[0], rec[1]]);
                    mirror.set_point(v, point_entry(&rec[2..]));
                }
            })?;
        self.points.reset_counters(ctx, TOUCHED..TOUCHED + 1);
        self.dirty_points = 0;
        // Entries stamped from the current frame on are listed again.
        self.sync_frame = self.frame_id + 1;
        Ok(())
    }

    /// The GPU buffers info-gain and query kernels read: (params, block keys, voxels).
    pub(crate) fn block_buffers(&self) -> (&wgpu::Buffer, &wgpu::Buffer, &wgpu::Buffer) {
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

    /// Reads every block slot back and rebuilds a map from it (slow; for tests and checks).
    pub fn read_all(&self, ctx: &GpuContext) -> Result<CpuVoxelMap> {
        let mut out = CpuVoxelMap::new(self.config)?;
        let keys: Vec<u32> = kernel::submit_and_read(
            ctx,
            kernel::encoder(ctx, "read keys"),
            &self.blocks.keys,
            self.blocks.capacity as usize * 2,
        )?;
        let data: Vec<u32> = kernel::submit_and_read(
            ctx,
            kernel::encoder(ctx, "read voxels"),
            &self.blocks.data,
            self.blocks.capacity as usize * VOXELS_PER_BLOCK,
        )?;
        for s in 0..self.blocks.capacity as usize {
            if keys[2 * s] == u32::MAX {
                continue;
            }
            out.copy_block_words(
                unpack_key([keys[2 * s], keys[2 * s + 1]]),
                &data[s * VOXELS_PER_BLOCK..(s + 1) * VOXELS_PER_BLOCK],
            );
        }
        let pw = POINT_WORDS as usize;
        let keys: Vec<u32> = kernel::submit_and_read(
            ctx,
            kernel::encoder(ctx, "read keys"),
            &self.points.keys,
            self.points.capacity as usize * 2,
        )?;
        let data: Vec<u32> = kernel::submit_and_read(
            ctx,
            kernel::encoder(ctx, "read points"),
            &self.points.data,
            self.points.capacity as usize * pw,
        )?;
        for s in 0..self.points.capacity as usize {
            if keys[2 * s] == u32::MAX {
                continue;
            }
            let entry = point_entry(&data[s * pw..(s + 1) * pw]);
            // Free-ray end voxels (discretize mode) hold no returns.
            if entry.count > 0 {
                out.set_point(unpack_key([keys[2 * s], keys[2 * s + 1]]), entry);
            }
        }
        out.frames = self.stats.frames;
        Ok(out)
    }
}

/// A point-store entry from its data words (the per-frame representative word is not kept).
fn point_entry(d: &[u32]) -> PointEntry {
    PointEntry {
        offset_sum: [d[0], d[1], d[2]],
        count: d[3],
        origin_sum: [d[4] as i32, d[5] as i32, d[6] as i32],
    }
}
