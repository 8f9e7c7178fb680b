// points → map: integrate ray ends into the voxel-hashed occupancy map.
// CPU twin: CpuVoxelMap::integrate (src/map/voxel_map_cpu.rs). Bindings match src/map/voxel_map.rs.
//
// traverse_rays (one invocation per ray): walks the exact voxel DDA from the
// sensor to the ray end, creating blocks as needed, and ORs per-frame flags
// into each voxel: "passed" for every voxel before the end, and for the end
// voxel "ended" (a return) or "passed" (no return: free up to the range).
// Idempotent, so the frame can be rerun after the table grows.
// traverse_unique (one invocation per distinct ray end, map.discretize): the
// same walk from the sensor to the centre of each distinct end voxel listed
// by insert_points (voxel_hash.wgsl), OctoMap's "discretize" mode: rays
// ending in the same voxel are cast once.
// The log-odds update that follows is occupancy_update.wgsl.

@group(0) @binding(0) var<uniform> map: MapParams;
@group(0) @binding(1) var<storage, read> ray_ends: array<vec4<f32>>;
// Sensor origin per frame (xyz, metres).
@group(0) @binding(2) var<storage, read> origins: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
// 512 voxel words per block slot.
@group(0) @binding(4) var<storage, read_write> voxels: array<atomic<u32>>;
// Last frame each block slot was touched in.
@group(0) @binding(5) var<storage, read_write> stamps: array<atomic<u32>>;
// Block slots touched this frame (each once).
@group(0) @binding(6) var<storage, read_write> touched: array<u32>;
// COUNTER_USED slots, COUNTER_TOUCHED slots, COUNTER_OVERFLOW (probe limit hit),
// COUNTER_OUT_OF_RANGE rays
@group(0) @binding(7) var<storage, read_write> counters: array<atomic<u32>>;
// Distinct ray ends of this frame (traverse_unique): key words (bit 31 of the
// second set for a free end), the point-store slot, unused.
@group(0) @binding(8) var<storage, read> unique_ends: array<vec4<u32>>;
// This pass's block slots (+1; 0 = not looked up yet) in a window of
// WINDOW_BLOCKS³ blocks around the sensor's block, zeroed before each traversal pass:
// a ray's blocks cost one load each instead of a hash probe and a stamp check.
@group(0) @binding(9) var<storage, read_write> window_slots: array<atomic<u32>>;
// Shards 1-3 of the voxel words, when the table is split (shared/block_shards.wgsl).
@group(0) @binding(10) var<storage, read_write> voxels1: array<atomic<u32>>;
@group(0) @binding(11) var<storage, read_write> voxels2: array<atomic<u32>>;
@group(0) @binding(12) var<storage, read_write> voxels3: array<atomic<u32>>;


fn touch(slot: u32) {
    if atomicLoad(&stamps[slot]) != map.frame_id {
        if atomicExchange(&stamps[slot], map.frame_id) != map.frame_id {
            touched[atomicAdd(&counters[COUNTER_TOUCHED], 1u)] = slot;
        }
    }
}

// Ray indices come from workgroup_id and local_invocation_id.x: llvmpipe
// computes global_invocation_id.y (and local_invocation_index) with integer
// divisions per SIMD lane, the x component with one remainder.
@compute @workgroup_size(64, 1, 1)
fn traverse_rays(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = map.first_ray + (wg.x + wg.y * groups.x) * 64u + lid.x;
    if i >= map.ray_count {
        return;
    }
    let end = ray_ends[i];
    let kind = ray_kind(end.w);
    if kind != RAY_KIND_HIT && kind != RAY_KIND_FREE {
        return;
    }
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    let origin = origins[map.frame_origin].xyz;
    if !to_fixed(origin, map, &qa) || !to_fixed(end.xyz, map, &qb)
        || any(vec3<u32>(abs(qb - qa)) > vec3<u32>(map.max_ray_fixed)) {
        atomicAdd(&counters[COUNTER_OUT_OF_RANGE], 1u);
        return;
    }
    walk(qa, qb, kind);
}

// Blocks a ray lists at a time (5 m at 5 cm crosses at most ~40; longer
// rays list the next ones when they run out).

// Walks the DDA from qa to qb, flagging voxels (the end voxel "ended" for a hit).
// The ray's blocks are walked at block resolution and created/touched first
// (up to WALK_BLOCKS at a time), then the voxel walk flags voxels in them,
// taking each next block's slot from the list: the block walk visits
// exactly the voxel walk's blocks, in order (dda_init_level). No hash probe
// sits inside the voxel loop: llvmpipe runs a branch's code for the whole
// SIMD group whenever any lane takes it, so a rarely-taken probe there would
// cost on every step.
fn walk(qa: vec3<i32>, qb: vec3<i32>, kind: u32) {
    var slots: array<u32, WALK_BLOCKS>;
    var claims = 0u;
    var coarse = dda_init_level(qa, qb, 7u);
    // Every ray of the pass starts in the sensor's block: the window is centred on it.
    let window_min = coarse.v - vec3<i32>(WINDOW_BLOCKS / 2);
    var coarse_done = false;
    var dda = dda_init(qa, qb);
    var block = block_of(dda.v);
    loop {
        // List the next blocks, starting with the one the voxel walk is in.
        var listed = 0u;
        loop {
            let s = window_block_slot(coarse.v, window_min, &claims);
            if s == NOT_FOUND {
                // Counted as an overflow or out of range: the frame is rerun or rejected.
                listed = 0u;
                break;
            }
            slots[listed] = s;
            listed++;
            if dda_done(coarse) {
                coarse_done = true;
                break;
            }
            dda_step(&coarse);
            if listed == WALK_BLOCKS {
                break;
            }
        }
        if listed == 0u {
            break;
        }
        var next = 0u;
        var slot = slots[0];
        var finished = false;
        loop {
            let b = block_of(dda.v);
            if any(b != block) {
                block = b;
                next++;
                if next == listed {
                    break;
                }
                slot = slots[next];
            }
            let last = dda_done(dda);
            let bit = select(VOXEL_FRAME_MISS, VOXEL_FRAME_HIT, last && kind == RAY_KIND_HIT);
            voxel_set_bit(slot, local_index(dda.v), bit);
            if last {
                finished = true;
                break;
            }
            dda_step(&dda);
        }
        if finished || coarse_done {
            break;
        }
    }
    if claims > 0u {
        atomicAdd(&counters[COUNTER_USED], claims);
    }
}

// WINDOW_BLOCKS blocks per side of the window (64: ±12.8 m at 5 cm).

// block_slot through the window: the first ray to reach a block in this pass
// looks it up and stores its slot; rays after it load the slot. Blocks
// outside the window are looked up directly.
fn window_block_slot(b: vec3<i32>, window_min: vec3<i32>, claims: ptr<function, u32>) -> u32 {
    let c = b - window_min;
    if any(c < vec3<i32>(0)) || any(c >= vec3<i32>(WINDOW_BLOCKS)) {
        return block_slot(b, claims);
    }
    let cell = u32(c.x | (c.y << WINDOW_SHIFT) | (c.z << (2u * WINDOW_SHIFT)));
    let known = atomicLoad(&window_slots[cell]);
    if known != 0u {
        return known - 1u;
    }
    let s = block_slot(b, claims);
    if s != NOT_FOUND {
        // Racing rays store the same slot (table_insert agrees on it).
        atomicStore(&window_slots[cell], s + 1u);
    }
    return s;
}

// Slot of block b (created if new) marked touched this frame; NOT_FOUND
// (counted as out of range or overflow) when it cannot be stored.
fn block_slot(b: vec3<i32>, claims: ptr<function, u32>) -> u32 {
    var key: vec2<u32>;
    if !pack_key(b, &key) {
        atomicAdd(&counters[COUNTER_OUT_OF_RANGE], 1u);
        return NOT_FOUND;
    }
    let slot = table_insert(key, map.block_mask, map.max_probes, claims);
    if slot == NOT_FOUND {
        atomicAdd(&counters[COUNTER_OVERFLOW], 1u);
        return NOT_FOUND;
    }
    touch(slot);
    return slot;
}

@compute @workgroup_size(64, 1, 1)
fn traverse_unique(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = (wg.x + wg.y * groups.x) * 64u + lid.x;
    if i >= map.ray_count {
        return;
    }
    let entry = unique_ends[i];
    let kind = select(RAY_KIND_HIT, RAY_KIND_FREE, (entry.y & FREE_END_BIT) != 0u);
    let v = unpack_key(vec2<u32>(entry.x, entry.y & 0x7fffffffu));
    var qa: vec3<i32>;
    let origin = origins[map.frame_origin].xyz;
    // insert_points checked the original ray's range; the centre is within 8 units of its end.
    let qb = v * FIXED_PER_VOXEL + vec3<i32>(FIXED_PER_VOXEL / 2);
    if !to_fixed(origin, map, &qa) {
        atomicAdd(&counters[COUNTER_OUT_OF_RANGE], 1u);
        return;
    }
    walk(qa, qb, kind);
}
