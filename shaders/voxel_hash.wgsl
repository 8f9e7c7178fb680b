// points → P̃: the voxel-downsampled point store, hashed by voxel. One entry
// per voxel that ended a ray: the sum of the returns' sub-voxel offsets
// (fixed point, 16 units per voxel), their count, and the sum of the sensor
// origins relative to the voxel (fixed point), i.e. the mean point and the
// mean direction it was seen from. Integer sums make the result independent
// of thread order. CPU twin: CpuVoxelMap::integrate (src/map/voxel_map_cpu.rs).
//
// insert_points: creates the entries of every hit voxel (idempotent; rerun after growth).
// accumulate_points: adds each return to its entry (runs once per frame, after insert).

@group(0) @binding(0) var<uniform> map: MapParams;
@group(0) @binding(1) var<storage, read> ray_ends: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> origins: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
// POINT_WORDS words per slot: offset sums x, y, z; count; origin sums x, y, z (i32 as u32).
@group(0) @binding(4) var<storage, read_write> point_data: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read_write> stamps: array<atomic<u32>>;
@group(0) @binding(6) var<storage, read_write> touched: array<u32>;
// [0] used slots, [1] touched slots, [2] overflows, [3] rays out of range
@group(0) @binding(7) var<storage, read_write> counters: array<atomic<u32>>;

const POINT_WORDS: u32 = 7u;

// The hit ray's fixed-point end and origin, or false to skip it.
fn hit_ray(i: u32, qa: ptr<function, vec3<i32>>, qb: ptr<function, vec3<i32>>, key: ptr<function, vec2<u32>>) -> bool {
    if i >= map.ray_count {
        return false;
    }
    let end = ray_ends[i];
    if u32(end.w) != 1u {
        return false;
    }
    let origin = origins[i / map.rays_per_frame].xyz;
    if !to_fixed(origin, map, qa) || !to_fixed(end.xyz, map, qb)
        || any(vec3<u32>(abs(*qb - *qa)) > vec3<u32>(map.max_ray_fixed)) {
        return false;
    }
    return pack_key(*qb >> vec3<u32>(4u), key);
}

@compute @workgroup_size(64, 1, 1)
fn insert_points(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    var key: vec2<u32>;
    if !hit_ray(map.first_ray + gid.x + gid.y * groups.x * 64u, &qa, &qb, &key) {
        return;
    }
    var claims = 0u;
    if table_insert(key, map.point_mask, map.max_probes, &claims) == NOT_FOUND {
        atomicAdd(&counters[2], 1u);
    }
    if claims > 0u {
        atomicAdd(&counters[0], claims);
    }
}

@compute @workgroup_size(64, 1, 1)
fn accumulate_points(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    var key: vec2<u32>;
    if !hit_ray(map.first_ray + gid.x + gid.y * groups.x * 64u, &qa, &qb, &key) {
        return;
    }
    let slot = table_lookup(key, map.point_mask, map.max_probes);
    if slot == NOT_FOUND {
        atomicAdd(&counters[2], 1u);
        return;
    }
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
    if atomicLoad(&stamps[slot]) != map.frame_id {
        if atomicExchange(&stamps[slot], map.frame_id) != map.frame_id {
            touched[atomicAdd(&counters[1], 1u)] = slot;
        }
    }
}
