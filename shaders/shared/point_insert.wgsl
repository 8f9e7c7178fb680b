// P̃ entry creation for one ray end, shared by insert_points (voxel_hash.wgsl,
// ray ends from a buffer) and insert_from_depth (map_from_depth.wgsl, ray
// ends computed from depth in place). CPU twin: CpuVoxelMap::integrate_frame.
// Also the per-frame accumulation of each distinct hit end's representative
// return (accumulate_unique, accumulate_from_depth).
// Declares the point-table kernels' bindings 0 and 2-10 (the layout of
// POINT_BINDINGS in src/map/voxel_map.rs); the kernels add their inputs.
// Needs: types.wgsl, voxel.wgsl, hash.wgsl.

@group(0) @binding(0) var<uniform> map: MapParams;
@group(0) @binding(2) var<storage, read> origins: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
// POINT_WORDS words per slot: offset sums x, y, z; count; origin sums x, y, z (i32 as u32);
// this frame's representative ray (bitwise-not of its index; 0 = none).
@group(0) @binding(4) var<storage, read_write> point_data: array<atomic<u32>>;
// Per slot, the last frame a return was added to it.
@group(0) @binding(5) var<storage, read_write> stamps: array<atomic<u32>>;
// Slots returns were added to since the last mirror sync (each once).
@group(0) @binding(6) var<storage, read_write> touched: array<u32>;
// COUNTER_USED slots, COUNTER_TOUCHED: slots in `touched` (reset at each mirror
// sync), COUNTER_OVERFLOW, COUNTER_OUT_OF_RANGE rays, COUNTER_UNIQUE_ENDS
@group(0) @binding(7) var<storage, read_write> counters: array<atomic<u32>>;
// Per slot, the last frame it was listed as a hit end.
@group(0) @binding(8) var<storage, read_write> end_stamps: array<atomic<u32>>;
// Distinct ray ends: key words (bit 31 of the second set for a free end),
// slot (hit ends; NOT_FOUND for free ends), unused.
@group(0) @binding(9) var<storage, read_write> unique_ends: array<vec4<u32>>;
// This frame's free-space ray ends, a set of keys (2 words per slot, 0 =
// empty: packed keys never have a zero word; a power of two of slots),
// cleared before every insert pass. Free ends live here, not in P̃: they are
// needed only to cast each distinct one once per frame, and kept in the
// point table they would fill it with entries that never get a return.
@group(0) @binding(10) var<storage, read_write> free_end_keys: array<atomic<u32>>;


// A usable ray end's kind (1 hit, 2 free), fixed-point origin and end, and
// end-voxel key; 0 to skip it (unusable, or out of range: counted).
fn usable_end(end: vec4<f32>, qa: ptr<function, vec3<i32>>, qb: ptr<function, vec3<i32>>, key: ptr<function, vec2<u32>>) -> u32 {
    let origin_ok = to_fixed(origins[map.frame_origin].xyz, map, qa);
    return usable_end_from(end, origin_ok, *qa, qb, key);
}

// usable_end with the sensor origin's fixed-point coordinates qa computed by
// the caller (origin_ok false: the origin is out of range).
fn usable_end_from(end: vec4<f32>, origin_ok: bool, qa: vec3<i32>, qb: ptr<function, vec3<i32>>, key: ptr<function, vec2<u32>>) -> u32 {
    let kind = ray_kind(end.w);
    if kind == 0u {
        return 0u;
    }
    if !origin_ok || !to_fixed(end.xyz, map, qb)
        || any(vec3<u32>(abs(*qb - qa)) > vec3<u32>(map.max_ray_fixed))
        || !pack_key(*qb >> vec3<u32>(4u), key) {
        atomicAdd(&counters[COUNTER_OUT_OF_RANGE], 1u);
        return 0u;
    }
    return kind;
}

// Compare-and-swap on the free-end set that retries spurious failures.
fn free_end_cas(index: u32, value: u32) -> u32 {
    for (var tries = 0u; tries < 64u; tries++) {
        let r = atomicCompareExchangeWeak(&free_end_keys[index], 0u, value);
        if r.exchanged || r.old_value != 0u {
            return r.old_value;
        }
    }
    return atomicLoad(&free_end_keys[index]);
}

// Adds `key` to the frame's free-end set: true for the one call that adds
// it, false for the others; also true once max_probes run out (an end listed
// twice is cast twice, which changes nothing: a frame's flags are OR-ed).
// The claim protocol is table_insert's (shared/hash.wgsl) with 0 as empty.
fn first_free_end(key: vec2<u32>) -> bool {
    let mask = arrayLength(&free_end_keys) / 2u - 1u;
    var slot = hash_key(key) & mask;
    for (var probe = 0u; probe < map.max_probes; probe++) {
        var k0 = atomicLoad(&free_end_keys[2u * slot]);
        if k0 == 0u {
            k0 = free_end_cas(2u * slot, key.x);
            if k0 == 0u {
                k0 = key.x;
            }
        }
        if k0 == key.x {
            let k1 = free_end_cas(2u * slot + 1u, key.y);
            if k1 == 0u {
                return true;
            }
            if k1 == key.y {
                return false;
            }
        }
        slot = (slot + 1u) & mask;
    }
    return true;
}

// Lists a distinct end of this frame for traverse_unique.
fn list_end(key: vec2<u32>, free: bool, slot: u32) {
    unique_ends[atomicAdd(&counters[COUNTER_UNIQUE_ENDS], 1u)] = vec4<u32>(key.x, key.y | select(0u, FREE_END_BIT, free), slot, 0u);
}

// Handles ray i's end voxel `key` (kind 1 hit, 2 free): a hit gets its P̃
// entry; with map.discretize a hit also elects the voxel's representative
// return (the lowest ray index), and the frame's first ray to each (voxel,
// kind) lists it in `unique_ends` (free ends only in discretize mode).
fn insert_end(i: u32, kind: u32, key: vec2<u32>) {
    if kind == RAY_KIND_FREE {
        if first_free_end(key) {
            list_end(key, true, NOT_FOUND);
        }
        return;
    }
    var claims = 0u;
    let slot = table_insert(key, map.point_mask, map.max_probes, &claims);
    if claims > 0u {
        atomicAdd(&counters[COUNTER_USED], claims);
    }
    if slot == NOT_FOUND {
        atomicAdd(&counters[COUNTER_OVERFLOW], 1u);
        return;
    }
    if map.discretize != 0u {
        // The lowest-index return of the frame represents the voxel in P̃.
        let mine = ~i;
        let rep = &point_data[slot * POINT_WORDS + 7u];
        if atomicLoad(rep) < mine {
            atomicMax(rep, mine);
        }
        // First ray of this frame to end in this voxel lists it.
        if atomicLoad(&end_stamps[slot]) != map.frame_id
            && atomicExchange(&end_stamps[slot], map.frame_id) != map.frame_id {
            list_end(key, false, slot);
        }
    }
}

// Adds one return (fixed-point origin qa, end qb) to entry `slot` and lists the entry for the next mirror sync.
fn add_return(slot: u32, qa: vec3<i32>, qb: vec3<i32>) {
    let corner = (qb >> vec3<u32>(4u)) * FIXED_PER_VOXEL;
    let offset = vec3<u32>(qb - corner);
    let origin = bitcast<vec3<u32>>(qa - corner);
    let base = slot * POINT_WORDS;
    atomicAdd(&point_data[base + 0u], offset.x);
    atomicAdd(&point_data[base + 1u], offset.y);
    atomicAdd(&point_data[base + 2u], offset.z);
    atomicAdd(&point_data[base + 3u], 1u);
    atomicAdd(&point_data[base + 4u], origin.x);
    atomicAdd(&point_data[base + 5u], origin.y);
    atomicAdd(&point_data[base + 6u], origin.z);
    // Listed once between two mirror syncs (stamps hold the last frame that added to the slot).
    if atomicLoad(&stamps[slot]) < map.sync_frame {
        if atomicMax(&stamps[slot], map.frame_id) < map.sync_frame {
            touched[atomicAdd(&counters[COUNTER_TOUCHED], 1u)] = slot;
        }
    }
}

// The representative ray (lowest index) of the frame's distinct end t, its
// election reset; NOT_FOUND for a free-space end or t past the list.
fn representative(t: u32, slot: ptr<function, u32>) -> u32 {
    if t >= atomicLoad(&counters[COUNTER_UNIQUE_ENDS]) {
        return NOT_FOUND;
    }
    let entry = unique_ends[t];
    if (entry.y & FREE_END_BIT) != 0u {
        return NOT_FOUND;
    }
    *slot = entry.z;
    let rep = &point_data[entry.z * POINT_WORDS + 7u];
    let i = ~atomicLoad(rep);
    atomicStore(rep, 0u);
    return i;
}

// Adds the representative return ending at `end` (world, metres) to entry `slot`.
fn add_representative(slot: u32, end: vec3<f32>) {
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    if !to_fixed(origins[map.frame_origin].xyz, map, &qa) || !to_fixed(end, map, &qb) {
        atomicAdd(&counters[COUNTER_OVERFLOW], 1u);
        return;
    }
    add_return(slot, qa, qb);
}
