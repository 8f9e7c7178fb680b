// points → P̃: the voxel-downsampled point store, hashed by voxel. One entry
// per voxel that ended a ray: the sum of the returns' sub-voxel offsets
// (fixed point, 16 units per voxel), their count, and the sum of the sensor
// origins relative to the voxel (fixed point), i.e. the mean point and the
// mean direction it was seen from. Integer sums make the result independent
// of thread order. With map.discretize, each frame adds one return per voxel
// (the lowest-index pixel's), so counts are frames, not pixels.
// CPU twin: CpuVoxelMap::integrate_frame (src/map/voxel_map_cpu.rs).
//
// insert_points: creates the entries of every hit voxel (idempotent; rerun after growth).
//   With map.discretize it also takes free-space rays (their end voxels go to
//   the frame's free-end set, not to P̃), lists each frame's distinct (end voxel, kind) pairs
//   once in `unique_ends` for traverse_unique (occupancy_raycast.wgsl), and
//   elects each voxel's representative return (the lowest pixel index). A ray
//   whose previous ray in the frame ends in the same voxel with the same kind
//   can change none of this and exits early. The per-ray part lives in
//   shared/point_insert.wgsl; map_from_depth.wgsl runs it on ray ends it
//   back-projects from depth itself.
// accumulate_points: adds each return to its entry (runs once per frame, after insert).
// accumulate_unique (discretize): adds each voxel's representative return,
//   one thread per distinct hit end, and resets the election.

// Bindings 0 and 2-10 (map parameters, origins, the point table) are
// declared in shared/point_insert.wgsl.
@group(0) @binding(1) var<storage, read> ray_ends: array<vec4<f32>>;

// The hit ray's fixed-point end and origin, or false to skip it.
fn hit_ray(i: u32, qa: ptr<function, vec3<i32>>, qb: ptr<function, vec3<i32>>, key: ptr<function, vec2<u32>>) -> bool {
    if i >= map.ray_count {
        return false;
    }
    let end = ray_ends[i];
    if end.w != 1.0 {
        return false;
    }
    let origin = origins[map.frame_origin].xyz;
    if !to_fixed(origin, map, qa) || !to_fixed(end.xyz, map, qb)
        || any(vec3<u32>(abs(*qb - *qa)) > vec3<u32>(map.max_ray_fixed)) {
        return false;
    }
    return pack_key(*qb >> vec3<u32>(4u), key);
}

// Ray indices come from workgroup_id and local_invocation_id.x (cheaper on
// llvmpipe than global_invocation_id.y, see occupancy_raycast.wgsl).
@compute @workgroup_size(256, 1, 1)
fn insert_points(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    var key: vec2<u32>;
    let i = map.first_ray + (wg.x + wg.y * groups.x) * 256u + lid.x;
    if i >= map.ray_count {
        return;
    }
    let kind = usable_end(ray_ends[i], &qa, &qb, &key);
    if kind == 0u || (kind == RAY_KIND_FREE && map.discretize == 0u) {
        return;
    }
    if map.discretize != 0u && i != map.first_ray {
        // Same end voxel and kind as the previous ray: nothing new to list or elect.
        let prev = ray_ends[i - 1u];
        var qp: vec3<i32>;
        if ray_kind(prev.w) == kind && to_fixed(prev.xyz, map, &qp) && all((qp >> vec3<u32>(4u)) == (qb >> vec3<u32>(4u))) {
            return;
        }
    }
    insert_end(i, kind, key);
}

@compute @workgroup_size(64, 1, 1)
fn accumulate_points(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    var key: vec2<u32>;
    let i = map.first_ray + (wg.x + wg.y * groups.x) * 64u + lid.x;
    if !hit_ray(i, &qa, &qb, &key) {
        return;
    }
    let slot = table_lookup(key, map.point_mask, map.max_probes);
    if slot == NOT_FOUND {
        atomicAdd(&counters[COUNTER_OVERFLOW], 1u);
        return;
    }

    add_return(slot, qa, qb);
}

@compute @workgroup_size(64, 1, 1)
fn accumulate_unique(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    var slot: u32;
    let i = representative((wg.x + wg.y * groups.x) * 64u + lid.x, &slot);
    if i != NOT_FOUND {
        add_representative(slot, ray_ends[i].xyz);
    }
}
