// map → answers: batched queries the planners ask of the occupancy map.
// One invocation per query. CPU twin: CpuVoxelMap::query (src/map/voxel_map_cpu.rs).
//   kind 0: state of the voxel containing a (0 unknown, 1 free, 2 occupied)
//   kind 1: 1 if every voxel within radius of a (box distance) is known free
//   kind 2: 1 if every voxel on the DDA from a to b is free (flags bit 0: or unknown)
//   kind 3: squared distance (fixed units²) from a to the nearest occupied voxel
//           within radius, or 0xffffffff if none
// Distances are from the fixed-point point to the voxel's box, in integers,
// so both twins agree exactly.

@group(0) @binding(0) var<uniform> map: MapParams;
@group(0) @binding(1) var<storage, read> queries: array<MapQuery>;
@group(0) @binding(2) var<storage, read_write> table_keys: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> voxels: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> answers: array<u32>;


fn state_at(v: vec3<i32>) -> u32 {
    var key: vec2<u32>;
    if !pack_key(block_of(v), &key) {
        return STATE_UNKNOWN;
    }
    let slot = table_lookup(key, map.block_mask, map.max_probes);
    if slot == NOT_FOUND {
        return STATE_UNKNOWN;
    }
    return voxel_state(atomicLoad(&voxels[slot * VOXELS_PER_BLOCK + local_index(v)]), map);
}

// Squared distance (fixed units) from q to the box of voxel v.
fn box_distance2(q: vec3<i32>, v: vec3<i32>) -> u32 {
    let lo = v * FIXED_PER_VOXEL;
    let hi = lo + vec3<i32>(FIXED_PER_VOXEL - 1);
    let d = vec3<u32>(max(max(lo - q, q - hi), vec3<i32>(0)));
    return dot(d, d);
}

// Kind 1 (want_free) or kind 3: scans the voxels whose box is within r of q.
fn scan_ball(q: vec3<i32>, r: u32, want_free: bool) -> u32 {
    let ri = i32(r);
    let lo = (q - vec3<i32>(ri)) >> vec3<u32>(4u);
    let hi = (q + vec3<i32>(ri)) >> vec3<u32>(4u);
    let r2 = r * r;
    var best = NO_OCCUPIED;
    for (var z = lo.z; z <= hi.z; z++) {
        for (var y = lo.y; y <= hi.y; y++) {
            for (var x = lo.x; x <= hi.x; x++) {
                let v = vec3<i32>(x, y, z);
                let d2 = box_distance2(q, v);
                if d2 > r2 {
                    continue;
                }
                let s = state_at(v);
                if want_free {
                    if s != STATE_FREE {
                        return 0u;
                    }
                } else if s == STATE_OCCUPIED {
                    best = min(best, d2);
                }
            }
        }
    }
    return select(best, 1u, want_free);
}

@compute @workgroup_size(64, 1, 1)
fn map_query(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = (wg.x + wg.y * groups.x) * 64u + lid.x;
    if i >= arrayLength(&queries) {
        return;
    }
    let query = queries[i];
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    if !to_fixed(query.a.xyz, map, &qa) || !to_fixed(query.b.xyz, map, &qb) {
        // Out of the map's range: nothing is known there.
        answers[i] = select(0u, NO_OCCUPIED, query.kind == 3u);
        return;
    }
    switch query.kind {
        case 0u: {
            answers[i] = state_at(qa >> vec3<u32>(4u));
        }
        case 1u: {
            answers[i] = scan_ball(qa, query.radius_fixed, true);
        }
        case 2u: {
            let allow_unknown = (query.flags & 1u) != 0u;
            var dda = dda_init(qa, qb);
            var ok = 1u;
            loop {
                let s = state_at(dda.v);
                if s == STATE_OCCUPIED || (s == STATE_UNKNOWN && !allow_unknown) {
                    ok = 0u;
                    break;
                }
                if dda_done(dda) {
                    break;
                }
                dda_step(&dda);
            }
            answers[i] = ok;
        }
        default: {
            answers[i] = scan_ball(qa, query.radius_fixed, false);
        }
    }
}
