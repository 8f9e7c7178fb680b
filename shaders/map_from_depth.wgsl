// depth → points → P̃ in one pass (map.discretize): insert_points
// (voxel_hash.wgsl) for a depth frame, back-projecting each pixel and its left
// neighbour in place (shared/ray_end.wgsl, the same function back_project.wgsl
// runs, so the ends are bit-identical) instead of reading a ray-end image:
// on llvmpipe the per-lane stores and loads of that image cost more than the
// arithmetic. Only rays that reach the hash table (the first of a run of
// pixels ending in the same voxel) write their end to `ray_ends`, where
// accumulate_unique reads each voxel's representative (the lowest-index such
// ray, which always reaches the table).
// CPU twin: back_project_cpu then CpuVoxelMap::integrate_frame.
// One workgroup per 64 pixels of one image row; map.frame_origin is the
// frame's index in the batch, map.first_ray its first pixel.

@group(0) @binding(0) var<uniform> map: MapParams;
@group(0) @binding(1) var<storage, read_write> ray_ends: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> origins: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> table_keys: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> point_data: array<atomic<u32>>;
@group(0) @binding(7) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read_write> end_stamps: array<atomic<u32>>;
@group(0) @binding(9) var<storage, read_write> unique_ends: array<vec4<u32>>;
@group(0) @binding(10) var<uniform> camera: Camera;
@group(0) @binding(11) var<storage, read> world_from_camera: array<mat4x4<f32>>;
// [frame][row v][column u], metres
@group(0) @binding(12) var<storage, read> depth_m: array<f32>;
@group(0) @binding(13) var<uniform> bp: BackProjectParams;

@compute @workgroup_size(64, 1, 1)
fn insert_from_depth(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let u = wg.x * 64u + lid.x;
    let v = wg.y;
    if u >= camera.width {
        return;
    }
    let i = map.first_ray + v * camera.width + u;
    let pose = world_from_camera[map.frame_origin];
    let carve = bp.no_return_is_free != 0u;
    let end = ray_end(camera, pose, u, v, depth_m[i], carve);
    var qa: vec3<i32>;
    var qb: vec3<i32>;
    var key: vec2<u32>;
    let kind = usable_end(end, &qa, &qb, &key);
    if kind == 0u {
        return;
    }
    if u > 0u {
        // Same end voxel and kind as the left neighbour: nothing new to list or elect.
        let prev = ray_end(camera, pose, u - 1u, v, depth_m[i - 1u], carve);
        var qp: vec3<i32>;
        if ray_kind(prev.w) == kind && to_fixed(prev.xyz, map, &qp) && all((qp >> vec3<u32>(4u)) == (qb >> vec3<u32>(4u))) {
            return;
        }
    }
    ray_ends[i] = end;
    insert_end(i, kind, key);
}
