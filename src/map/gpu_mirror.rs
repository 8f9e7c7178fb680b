//! The GPU map's CPU mirror: copying the blocks and P̃ entries changed since
//! the last sync back into [`GpuVoxelMap::mirror`] (what planners read), and
//! reading the whole map back for checks.

use glam::IVec3;

use super::hash_table::TOUCHED;
use super::voxel::{VOXELS_PER_BLOCK, unpack_key};
use super::voxel_map::{GpuVoxelMap, POINT_WORDS};
use super::voxel_map_cpu::{CpuVoxelMap, PointEntry};
use crate::error::Result;
use crate::gpu::GpuContext;

impl GpuVoxelMap {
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
    pub(super) fn sync_points(&mut self, ctx: &GpuContext) -> Result<()> {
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

    /// Reads every block slot back and rebuilds a map from it (slow; for tests and checks).
    pub fn read_all(&self, ctx: &GpuContext) -> Result<CpuVoxelMap> {
        let mut out = CpuVoxelMap::new(self.config)?;
        let keys = self.blocks.read_keys(ctx)?;
        let data = self.blocks.read_data(ctx)?;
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
        let keys = self.points.read_keys(ctx)?;
        let data = self.points.read_data(ctx)?;
        for s in 0..self.points.capacity as usize {
            if keys[2 * s] == u32::MAX {
                continue;
            }
            let entry = point_entry(&data[s * pw..(s + 1) * pw]);
            out.set_point(unpack_key([keys[2 * s], keys[2 * s + 1]]), entry);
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
