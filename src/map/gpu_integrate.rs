//! The GPU map's per-frame passes (the integrator): ray traversal and P̃
//! insertion, rerun after table growth until nothing overflows, then the
//! log-odds update, the P̃ sums and one readback. The public entry points
//! are [`GpuVoxelMap::integrate_frames`] and
//! [`GpuVoxelMap::integrate_ray_ends`].

use super::hash_table::{self, OUT_OF_RANGE, OVERFLOW, TOUCHED, UNIQUE_ENDS, USED};
use super::voxel_map::{GpuVoxelMap, GrowthCause};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::gpu::constants::COLUMN_RUN;
use crate::gpu::kernel;
use crate::sensor::back_project::DepthBatch;

/// The rays of one frame within a multi-frame batch: indices `first..end`
/// (for a distinct-end pass, `end` is the number of distinct ends), with
/// `per_frame` rays per frame of the batch.
#[derive(Clone, Copy, Debug)]
pub(super) struct FrameRays {
    pub(super) first: usize,
    pub(super) end: usize,
    pub(super) per_frame: usize,
}

impl FrameRays {
    fn count(&self) -> usize {
        self.end - self.first
    }
}

/// The per-batch buffers a frame's passes bind: ray ends and sensor origins,
/// or (discretized mode from depth) the depth batch the kernels back-project.
#[derive(Clone, Copy)]
pub(super) struct FrameBuffers<'b> {
    pub(super) ends: &'b wgpu::Buffer,
    pub(super) origins: &'b wgpu::Buffer,
    pub(super) depth: Option<&'b DepthBatch>,
}

/// Which table a growing pass writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum TableKind {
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

impl GpuVoxelMap {
    pub(super) fn write_params(&self, ctx: &GpuContext, rays: FrameRays) {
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
            &t.data[0],
            &t.stamps,
            &t.touched,
            &t.counters,
            &self.unique_ends,
            &self.window_slots,
            &t.data[1],
            &t.data[2],
            &t.data[3],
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
        if pass == PointPass::Insert {
            // A frame's insert pass, or its rerun after growth, starts with no free ends.
            enc.clear_buffer(&self.free_ends, 0, None);
        }
        let mut buffers = vec![
            &self.params,
            bufs.depth.map_or(bufs.ends, |b| &b.ends),
            bufs.origins,
            &t.keys,
            &t.data[0],
            &t.stamps,
            &t.touched,
            &t.counters,
            &t.end_stamps,
            &self.unique_ends,
            &self.free_ends,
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
                TableKind::Blocks => self.grow_blocks(ctx, GrowthCause::Overflow, c[USED])?,
                TableKind::Points => self.grow_points(ctx, GrowthCause::Overflow, c[USED])?,
            }
            self.stats.reruns += 1;
        }
    }

    /// Integrates one frame: rays `rays` of `bufs`.
    pub(super) fn integrate_one(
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
        let (blocks, points) = (self.stats.blocks_used, self.stats.points_used);
        if blocks as f64 > max_load * self.blocks.capacity as f64 {
            self.grow_blocks(ctx, GrowthCause::Load, blocks)?;
        }
        if points as f64 > max_load * self.points.capacity as f64 {
            self.grow_points(ctx, GrowthCause::Load, points)?;
        }
        if self.config.discretize && self.unique_capacity < 2 * per_frame {
            self.unique_capacity = 2 * per_frame;
            self.unique_ends =
                kernel::storage_zeroed(ctx, "unique ray ends", self.unique_capacity as u64 * 16)?;
            // At most half full: every ray of a frame could be a distinct free end.
            let slots = self.unique_capacity.next_power_of_two() as u64;
            self.free_ends = kernel::storage_zeroed(ctx, "free ray ends", slots * 8)?;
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
}
