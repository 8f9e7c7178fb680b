// P̃ entry creation for one ray end, shared by insert_points (voxel_hash.wgsl,
// ray ends from a buffer) and insert_from_depth (map_from_depth.wgsl, ray
// ends computed from depth in place). CPU twin: CpuVoxelMap::integrate_frame.
// Needs: types.wgsl, voxel.wgsl, hash.wgsl, and the bindings `map`, `origins`,
// `table_keys`, `point_data`, `counters`, `end_stamps`, `unique_ends` of voxel_hash.wgsl.

const POINT_WORDS: u32 = 8u;
const FREE_END_BIT: u32 = 0x80000000u;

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
        atomicAdd(&counters[3], 1u);
        return 0u;
    }
    return kind;
}

// Creates the P̃ entry of ray i's end voxel `key` (kind 1 hit, 2 free); with
// map.discretize also elects the voxel's representative return (the lowest
// ray index) and lists the frame's first (voxel, kind) pair in `unique_ends`.
fn insert_end(i: u32, kind: u32, key: vec2<u32>) {
    var claims = 0u;
    let slot = table_insert(key, map.point_mask, map.max_probes, &claims);
    if claims > 0u {
        atomicAdd(&counters[0], claims);
    }
    if slot == NOT_FOUND {
        atomicAdd(&counters[2], 1u);
        return;
    }
    if map.discretize != 0u {
        if kind == 1u {
            // The lowest-index return of the frame represents the voxel in P̃.
            let mine = ~i;
            let rep = &point_data[slot * POINT_WORDS + 7u];
            if atomicLoad(rep) < mine {
                atomicMax(rep, mine);
            }
        }
        // First ray of this frame to end in this voxel with this kind lists it.
        let stamp = 2u * slot + kind - 1u;
        if atomicLoad(&end_stamps[stamp]) != map.frame_id
            && atomicExchange(&end_stamps[stamp], map.frame_id) != map.frame_id {
            unique_ends[atomicAdd(&counters[4], 1u)] = vec4<u32>(key.x, key.y | select(0u, FREE_END_BIT, kind == 2u), slot, 0u);
        }
    }
}
