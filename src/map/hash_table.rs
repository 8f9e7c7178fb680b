//! GPU buffers of one open-addressing hash table (the layout the map kernels
//! use, see `shaders/shared/hash.wgsl`): 2 key words per slot (empty =
//! 0xffffffff), `words_per_slot` data words per slot, a per-slot frame stamp,
//! the list of slots touched (blocks: this frame; points: since the last
//! mirror sync), and counters
//! `[used slots, touched slots, overflows, rays out of range, distinct ray ends, ...]`.
//! Capacities are powers of two; growth doubles them via `map_rehash.wgsl`.
//! The data words may be split over several buffers ("shards", bound as
//! separate bindings; `shaders/shared/block_shards.wgsl`) when a table
//! outgrows the adapter's largest storage binding.

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::types::{GpuGatherParams, GpuRehashParams};

use crate::gpu::constants as shared;

/// Index of each counter in [`GpuTable::counters`] (`COUNTER_*` in WGSL).
pub const USED: usize = shared::COUNTER_USED as usize;
pub const TOUCHED: usize = shared::COUNTER_TOUCHED as usize;
pub const OVERFLOW: usize = shared::COUNTER_OVERFLOW as usize;
pub const OUT_OF_RANGE: usize = shared::COUNTER_OUT_OF_RANGE as usize;
/// Point table only: distinct ray ends this frame (discretize mode).
pub const UNIQUE_ENDS: usize = shared::COUNTER_UNIQUE_ENDS as usize;
/// Words in [`GpuTable::counters`].
pub const COUNTERS: usize = shared::COUNTERS as usize;
/// Slots of at least this many data words are moved by copy commands when a
/// table grows (a memcpy on CPU adapters), smaller ones by the rehash kernel.
const HOST_COPY_WORDS: u32 = 64;

/// How far the keys of a table sit from their home slots (linear probing
/// from `hash_key(key) & mask`), for diagnosing growth.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProbeStats {
    /// Occupied slots.
    pub used: u32,
    /// Probes the hardest present key needs to be found (1: at its home slot).
    pub longest: u32,
    /// Mean probes of the present keys.
    pub mean: f32,
    /// Longest cyclic run of occupied slots: an insert whose home slot lies
    /// in it probes up to the run's end, so this bounds the next insert.
    pub longest_run: u32,
}

/// Probe statistics of a key array (2 words per slot, `EMPTY_KEY` in the
/// first word of an empty slot; the slot count a power of two).
pub fn probe_stats(keys: &[u32]) -> ProbeStats {
    let slots = keys.len() / 2;
    debug_assert!(slots.is_power_of_two());
    let mask = slots as u32 - 1;
    let occupied = |s: usize| keys[2 * s] != shared::EMPTY_KEY;
    let mut stats = ProbeStats::default();
    let mut total = 0u64;
    for s in (0..slots).filter(|&s| occupied(s)) {
        let home = crate::map::voxel::hash_key([keys[2 * s], keys[2 * s + 1]]) & mask;
        let probes = (s as u32).wrapping_sub(home) & mask;
        stats.used += 1;
        stats.longest = stats.longest.max(probes + 1);
        total += probes as u64 + 1;
    }
    stats.mean = if stats.used == 0 {
        0.0
    } else {
        (total as f64 / stats.used as f64) as f32
    };
    // Runs, starting after an empty slot so none is split by the wrap.
    if let Some(start) = (0..slots).find(|&s| !occupied(s)) {
        let mut run = 0u32;
        for i in 1..=slots {
            if occupied((start + i) % slots) {
                run += 1;
                stats.longest_run = stats.longest_run.max(run);
            } else {
                run = 0;
            }
        }
    } else {
        stats.longest_run = slots as u32;
    }
    stats
}

/// How large a table's data buffers may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TableLimits {
    /// Largest buffer the kernels may bind, bytes.
    pub max_binding: u64,
    /// Buffers the data may be split over (the kernels' shard bindings).
    pub max_shards: u32,
}

/// Slots per shard for a table of `capacity` slots of `words_per_slot`
/// words: the whole table when it fits one binding, else the largest power
/// of two of slots that does; an error when more than `max_shards` are needed.
pub fn shard_slots(
    label: &str,
    capacity: u32,
    words_per_slot: u32,
    limits: TableLimits,
) -> Result<u32> {
    let slot_bytes = words_per_slot as u64 * 4;
    let data_bytes = capacity as u64 * slot_bytes;
    if data_bytes <= limits.max_binding {
        return Ok(capacity);
    }
    let per_binding = limits.max_binding / slot_bytes;
    let per_shard = if per_binding == 0 {
        0
    } else {
        1u32 << per_binding.ilog2().min(31)
    };
    if per_shard == 0 || capacity / per_shard > limits.max_shards {
        return Err(Error::gpu(
            format!("growing the map's {label} table"),
            format!(
                "{capacity} slots need {data_bytes} bytes; this adapter binds at most {} bytes per buffer \
                 and the table splits over at most {} buffers (use a coarser voxel size or a smaller scene)",
                limits.max_binding, limits.max_shards
            ),
        ));
    }
    Ok(per_shard)
}

/// Slot-indexed data spread over buffers of `slots_per_shard` slots each,
/// starting `base` bytes into each: a table's data, or a staging buffer.
#[derive(Clone, Copy)]
struct SlotSpace<'b> {
    buffers: &'b [wgpu::Buffer],
    slots_per_shard: u64,
    base: u64,
}

impl SlotSpace<'_> {
    fn shard(&self, slot: u64) -> u64 {
        slot / self.slots_per_shard
    }

    /// The buffer and byte offset of `slot`.
    fn locate(&self, slot: u64, slot_bytes: u64) -> (&wgpu::Buffer, u64) {
        let shard = self.shard(slot);
        (
            &self.buffers[shard as usize],
            self.base + (slot - shard * self.slots_per_shard) * slot_bytes,
        )
    }
}

/// One hash table on the GPU.
pub struct GpuTable {
    pub label: &'static str,
    pub capacity: u32,
    pub words_per_slot: u32,
    pub keys: wgpu::Buffer,
    /// The data words: `limits.max_shards` buffers of `slots_per_shard`
    /// slots each; those past `capacity / slots_per_shard` are 16-byte
    /// placeholders that fill the kernels' unused shard bindings.
    pub data: Vec<wgpu::Buffer>,
    pub slots_per_shard: u32,
    pub limits: TableLimits,
    pub stamps: wgpu::Buffer,
    pub touched: wgpu::Buffer,
    pub counters: wgpu::Buffer,
    /// One frame stamp per slot (the last frame it was listed as a hit end) for per-frame ray dedup.
    pub end_stamps: wgpu::Buffer,
    /// Output of [`GpuTable::gather_touched`], reused between frames.
    gathered: kernel::Readback,
    /// Staging of [`GpuTable::read_slots`], reused between frames.
    slot_copies: kernel::Readback,
}

impl GpuTable {
    /// GPU bytes a table of `capacity` slots needs.
    pub fn bytes_for(capacity: u32, words_per_slot: u32) -> u64 {
        capacity as u64 * (words_per_slot as u64 + 5) * 4 + 16
    }

    /// An empty table.
    pub fn new(
        ctx: &GpuContext,
        label: &'static str,
        capacity: u32,
        words_per_slot: u32,
        limits: TableLimits,
    ) -> Result<Self> {
        assert!(
            capacity.is_power_of_two() && words_per_slot.is_power_of_two(),
            "table capacity and words per slot must be powers of two (map_rehash.wgsl, map_gather.wgsl)"
        );
        let slots_per_shard = shard_slots(label, capacity, words_per_slot, limits)?;
        let shard_bytes = slots_per_shard as u64 * words_per_slot as u64 * 4;
        let used = capacity / slots_per_shard;
        let data = (0..limits.max_shards.max(1))
            .map(|k| kernel::storage_zeroed(ctx, label, if k < used { shard_bytes } else { 16 }))
            .collect::<Result<Vec<_>>>()?;
        let keys = kernel::storage_zeroed(ctx, label, capacity as u64 * 8)?;
        ctx.queue.write_buffer(
            &keys,
            0,
            bytemuck::cast_slice(&vec![u32::MAX; capacity as usize * 2]),
        );
        Ok(Self {
            label,
            capacity,
            words_per_slot,
            keys,
            data,
            slots_per_shard,
            limits,
            stamps: kernel::storage_zeroed(ctx, label, capacity as u64 * 4)?,
            touched: kernel::storage_zeroed(ctx, label, capacity as u64 * 4)?,
            counters: kernel::storage_zeroed(ctx, label, COUNTERS as u64 * 4)?,
            end_stamps: kernel::storage_zeroed(ctx, label, capacity as u64 * 4)?,
            gathered: kernel::Readback::default(),
            slot_copies: kernel::Readback::default(),
        })
    }

    /// Zeroes the counters in `range` (those a pass recounts; `used` is never reset).
    pub fn reset_counters(&self, ctx: &GpuContext, range: std::ops::Range<usize>) {
        debug_assert!(range.start > USED && range.end <= COUNTERS);
        ctx.queue.write_buffer(
            &self.counters,
            range.start as u64 * 4,
            bytemuck::cast_slice(&[0u32; COUNTERS][range]),
        );
    }

    /// Reads the key array (2 words per slot; waits for the GPU).
    pub fn read_keys(&self, ctx: &GpuContext) -> Result<Vec<u32>> {
        kernel::submit_and_read(
            ctx,
            kernel::encoder(ctx, "read keys"),
            &self.keys,
            self.capacity as usize * 2,
        )
    }

    /// Reads the counters (waits for the GPU).
    pub fn read_counters(&self, ctx: &GpuContext) -> Result<[u32; COUNTERS]> {
        let v: Vec<u32> = kernel::submit_and_read(
            ctx,
            kernel::encoder(ctx, "read counters"),
            &self.counters,
            COUNTERS,
        )?;
        Ok(v.try_into().expect("COUNTERS words"))
    }

    /// A copy of this table with `new_capacity` slots (same keys and data;
    /// stamps cleared), and for tables moved by copy commands the new slot
    /// of each old slot (`u32::MAX` for empty ones).
    pub fn rehashed(
        &self,
        ctx: &GpuContext,
        rehash: &Kernel,
        new_capacity: u32,
        max_probes: u32,
    ) -> Result<(Self, Option<Vec<u32>>)> {
        let new = GpuTable::new(
            ctx,
            self.label,
            new_capacity,
            self.words_per_slot,
            self.limits,
        )?;
        // Big slots (voxel blocks) move buffer to buffer, small ones in the kernel.
        let host_copies = self.words_per_slot >= HOST_COPY_WORDS;
        let params = kernel::uniform_from(
            ctx,
            "rehash params",
            &GpuRehashParams {
                old_capacity: self.capacity,
                new_mask: new_capacity - 1,
                words_per_slot: self.words_per_slot,
                max_probes,
                copy_data: !host_copies as u32,
                _pad: [0; 3],
            },
        );
        let mut enc = kernel::encoder(ctx, "rehash");
        rehash.record(
            ctx,
            &mut enc,
            &[
                &params,
                &self.keys,
                // Only tables of one shard copy their data in the kernel (points).
                &self.data[0],
                &new.keys,
                &new.data[0],
                &new.counters,
                // scratch until the next frame: new slot per old slot
                &new.touched,
            ],
            grid_2d(self.capacity.div_ceil(64)),
        );
        let mut moved_slots = None;
        assert!(
            host_copies
                || self.slots_per_shard == self.capacity && new.slots_per_shard == new_capacity,
            "tables of small slots ({}) are never split",
            self.label
        );
        if host_copies {
            let moved: Vec<u32> =
                kernel::submit_and_read(ctx, enc, &new.touched, self.capacity as usize)?;
            let mut enc = kernel::encoder(ctx, "rehash copies");
            let pairs = moved
                .iter()
                .enumerate()
                .filter(|(_, to)| **to != u32::MAX)
                .map(|(old, to)| (old as u64, *to as u64));
            let bytes = self.words_per_slot as u64 * 4;
            copy_slot_runs(&mut enc, self.space(), new.space(), bytes, pairs);
            ctx.queue.submit([enc.finish()]);
            moved_slots = Some(moved);
        } else {
            ctx.queue.submit([enc.finish()]);
        }
        let before = self.read_counters(ctx)?[USED];
        let after = new.read_counters(ctx)?;
        if after[OVERFLOW] != 0 || after[USED] != before {
            return Err(Error::gpu(
                format!("rehashing the map's {} table", self.label),
                format!(
                    "moved {} of {before} slots ({} overflowed)",
                    after[USED], after[OVERFLOW]
                ),
            ));
        }
        Ok((new, moved_slots))
    }

    /// Calls `f(keys, data)` with the whole key array (2 words per slot) and
    /// the data words of `slots` (ascending, distinct) one after another,
    /// copied buffer to buffer: no kernel, so on a CPU adapter it costs a
    /// memcpy rather than a gather kernel's per-lane loads.
    pub fn read_slots<R>(
        &mut self,
        ctx: &GpuContext,
        slots: &[u32],
        f: impl FnOnce(&[u32], &[u32]) -> R,
    ) -> Result<R> {
        debug_assert!(slots.windows(2).all(|w| w[0] < w[1]));
        let key_bytes = self.capacity as u64 * 8;
        let slot_bytes = self.words_per_slot as u64 * 4;
        let total = key_bytes + slots.len() as u64 * slot_bytes;
        let staging = self.slot_copies.staging(ctx, total).clone();
        let mut enc = kernel::encoder(ctx, "read slots");
        enc.copy_buffer_to_buffer(&self.keys, 0, &staging, 0, key_bytes);
        let pairs = slots.iter().enumerate().map(|(i, s)| (*s as u64, i as u64));
        let to = SlotSpace {
            buffers: std::slice::from_ref(&staging),
            slots_per_shard: u64::MAX,
            base: key_bytes,
        };
        copy_slot_runs(&mut enc, self.space(), to, slot_bytes, pairs);
        let key_words = (key_bytes / 4) as usize;
        self.slot_copies
            .submit_and_map_with(ctx, enc, (total / 4) as usize, |w: &[u32]| {
                f(&w[..key_words], &w[key_words..])
            })
    }

    /// Where the data of each slot lies.
    fn space(&self) -> SlotSpace<'_> {
        SlotSpace {
            buffers: &self.data,
            slots_per_shard: self.slots_per_shard as u64,
            base: 0,
        }
    }

    /// Reads the data words of every slot, in slot order (waits for the GPU).
    pub fn read_data(&self, ctx: &GpuContext) -> Result<Vec<u32>> {
        let shard_words = self.slots_per_shard as usize * self.words_per_slot as usize;
        let mut out = Vec::with_capacity(self.capacity as usize * self.words_per_slot as usize);
        for shard in &self.data[..(self.capacity / self.slots_per_shard) as usize] {
            let words: Vec<u32> = kernel::submit_and_read(
                ctx,
                kernel::encoder(ctx, "read data"),
                shard,
                shard_words,
            )?;
            out.extend_from_slice(&words);
        }
        Ok(out)
    }

    /// Calls `f` on the slots touched this frame as `[key0, key1, data...]`
    /// records, read in place.
    pub fn gather_touched<R>(
        &mut self,
        ctx: &GpuContext,
        gather: &Kernel,
        count: u32,
        f: impl FnOnce(&[u32]) -> R,
    ) -> Result<R> {
        if count == 0 {
            return Ok(f(&[]));
        }
        let stride = self.words_per_slot as u64 + 2;
        let out = self
            .gathered
            .storage(ctx, "gathered", count as u64 * stride * 4)?;
        let params = kernel::uniform_from(
            ctx,
            "gather params",
            &GpuGatherParams {
                count,
                words_per_slot: self.words_per_slot,
                _pad: [0; 2],
            },
        );
        assert_eq!(
            self.slots_per_shard, self.capacity,
            "gathered tables are never split"
        );
        let mut enc = kernel::encoder(ctx, "gather");
        gather.record(
            ctx,
            &mut enc,
            &[&params, &self.keys, &self.data[0], &self.touched, out],
            grid_2d(count.div_ceil(64)),
        );
        self.gathered
            .submit_and_read_with(ctx, enc, (count as u64 * stride) as usize, f)
    }
}

/// Records copies of slots `src` → `dst` (slot indices, `slot_bytes` each),
/// one copy command per run in which both indices advance by one within
/// one shard on each side.
fn copy_slot_runs(
    enc: &mut wgpu::CommandEncoder,
    src: SlotSpace,
    dst: SlotSpace,
    slot_bytes: u64,
    pairs: impl Iterator<Item = (u64, u64)>,
) {
    let mut run: Option<(u64, u64, u64)> = None;
    let mut flush = |(s, d, n): (u64, u64, u64)| {
        let (from, from_offset) = src.locate(s, slot_bytes);
        let (to, to_offset) = dst.locate(d, slot_bytes);
        enc.copy_buffer_to_buffer(from, from_offset, to, to_offset, n * slot_bytes);
    };
    for (s, d) in pairs {
        run = match run {
            Some((s0, d0, n))
                if s == s0 + n
                    && d == d0 + n
                    && src.shard(s) == src.shard(s0)
                    && dst.shard(d) == dst.shard(d0) =>
            {
                Some((s0, d0, n + 1))
            }
            Some(r) => {
                flush(r);
                Some((s, d, 1))
            }
            None => Some((s, d, 1)),
        };
    }
    if let Some(r) = run {
        flush(r);
    }
}

/// Workgroup grid covering `n` workgroups (x ≤ 65535).
pub fn grid_2d(n: u32) -> [u32; 3] {
    let x = n.clamp(1, 65535);
    [x, n.div_ceil(x).max(1), 1]
}
