// map: the per-frame occupancy update after the traversal passes of
// occupancy_raycast.wgsl. apply_frame (one workgroup per block the frame
// touched): one OctoMap-style log-odds update per flagged voxel: a voxel that
// ended any ray gets the hit update ("occupied wins"), otherwise a passed
// voxel gets the miss update; clamped; the frame flags are cleared.
// CPU twin: the update step of CpuVoxelMap::integrate (src/map/voxel_map_cpu.rs).
// Bindings are occupancy_raycast.wgsl's (the same bind group), but nothing
// else writes these voxels during this pass, so they are plain words here:
// llvmpipe turns every atomic access into a loop over SIMD lanes.

@group(0) @binding(0) var<uniform> map: MapParams;
// 512 voxel words per block slot.
@group(0) @binding(4) var<storage, read_write> voxels: array<u32>;
// Block slots touched this frame (each once).
@group(0) @binding(6) var<storage, read_write> touched: array<u32>;
// COUNTER_TOUCHED: touched slots
@group(0) @binding(7) var<storage, read_write> counters: array<u32>;
// Shards 1-3 of the voxel words when the table is split (the layout of
// shared/block_shards.wgsl, as plain words: nothing else writes them here).
@group(0) @binding(10) var<storage, read_write> voxels1: array<u32>;
@group(0) @binding(11) var<storage, read_write> voxels2: array<u32>;
@group(0) @binding(12) var<storage, read_write> voxels3: array<u32>;

// Word `index` of shard `shard` (uniform per workgroup: one block each).
fn shard_get(shard: u32, index: u32) -> u32 {
    switch shard {
        case 0u: { return voxels[index]; }
        case 1u: { return voxels1[index]; }
        case 2u: { return voxels2[index]; }
        default: { return voxels3[index]; }
    }
}

fn shard_put(shard: u32, index: u32, word: u32) {
    switch shard {
        case 0u: { voxels[index] = word; }
        case 1u: { voxels1[index] = word; }
        case 2u: { voxels2[index] = word; }
        default: { voxels3[index] = word; }
    }
}

@compute @workgroup_size(64, 1, 1)
fn apply_frame(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
) {
    // local_invocation_id.x, not local_invocation_index: llvmpipe derives the
    // index from all three id components (integer divisions per SIMD lane).
    let lane = local.x;
    let t = wg.x + wg.y * groups.x;
    if t >= counters[COUNTER_TOUCHED] {
        return;
    }
    let slot = touched[t];
    let shift = shard_shift();
    let shard = slot >> shift;
    let base = shard_index(slot, 0u, shift);
    for (var k = lane; k < VOXELS_PER_BLOCK; k += 64u) {
        let word = shard_get(shard, base + k);
        if (word & (VOXEL_FRAME_MISS | VOXEL_FRAME_HIT)) == 0u {
            continue;
        }
        var l = select(0, voxel_logodds(word), (word & VOXEL_OBSERVED) != 0u);
        l += select(map.l_miss, map.l_hit, (word & VOXEL_FRAME_HIT) != 0u);
        l = clamp(l, map.l_min, map.l_max);
        shard_put(shard, base + k, (bitcast<u32>(l) & 0xffffu) | VOXEL_OBSERVED);
    }
}
