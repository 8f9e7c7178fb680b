// depth → points → P̃ in one pass (map.discretize): insert_points
// (voxel_hash.wgsl) for a depth frame, back-projecting each pixel in place
// (shared/ray_end.wgsl, the same function back_project.wgsl runs, so the ends
// are bit-identical) instead of reading a ray-end image: on llvmpipe the
// per-lane stores and loads of that image cost more than the arithmetic.
// Each invocation walks COLUMN_RUN pixels down one image column; a pixel whose
// end voxel and kind equal the pixel above it can change nothing and skips the
// table (the pixel above it has a lower index, so each voxel's lowest-index
// ray, its representative, always reaches the table).
// accumulate_from_depth is accumulate_unique (voxel_hash.wgsl) with the
// representative's ray end back-projected again from its pixel.
// CPU twin: back_project_cpu then CpuVoxelMap::integrate_frame.
// One workgroup per 64 columns × COLUMN_RUN rows; map.frame_origin is the
// frame's index in the batch, map.first_ray its first pixel.

// Bindings 0 and 2-10 (map parameters, origins, the point table) are
// declared in shared/point_insert.wgsl.
@group(0) @binding(11) var<uniform> camera: Camera;
@group(0) @binding(12) var<storage, read> world_from_camera: array<mat4x4<f32>>;
// [frame][row v][column u], metres
@group(0) @binding(13) var<storage, read> depth_m: array<f32>;
@group(0) @binding(14) var<uniform> bp: BackProjectParams;

// Each invocation walks COLUMN_RUN rows (a shared constant, src/gpu/constants.rs).

@compute @workgroup_size(64, 1, 1)
fn insert_from_depth(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let u = wg.x * 64u + lid.x;
    if u >= camera.width {
        return;
    }
    let v0 = wg.y * COLUMN_RUN;
    let rows = min(COLUMN_RUN, camera.height - min(v0, camera.height));
    let pose = world_from_camera[map.frame_origin];
    let carve = bp.no_return_is_free != 0u;
    // The sensor origin in fixed point, the same for the whole column.
    var qa: vec3<i32>;
    let origin_ok = to_fixed(origins[map.frame_origin].xyz, map, &qa);
    // End voxel and kind of the pixel above (kind 0: none yet).
    var above_kind = 0u;
    var above_voxel: vec3<i32>;
    for (var r = 0u; r < rows; r++) {
        let v = v0 + r;
        let i = map.first_ray + v * camera.width + u;
        let end = ray_end(camera, pose, u, v, depth_m[i], carve);
        var qb: vec3<i32>;
        var key: vec2<u32>;
        let kind = usable_end_from(end, origin_ok, qa, &qb, &key);
        let voxel = qb >> vec3<u32>(4u);
        // Same end voxel and kind as the pixel above: nothing new to list or elect.
        let repeat = kind == above_kind && all(voxel == above_voxel);
        above_kind = kind;
        above_voxel = voxel;
        if kind != 0u && !repeat {
            insert_end(i, kind, key);
        }
    }
}

@compute @workgroup_size(64, 1, 1)
fn accumulate_from_depth(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    var slot: u32;
    let i = representative((wg.x + wg.y * groups.x) * 64u + lid.x, &slot);
    if i == NOT_FOUND {
        return;
    }
    let pixel = i - map.first_ray;
    let u = pixel % camera.width;
    let v = pixel / camera.width;
    let end = ray_end(camera, world_from_camera[map.frame_origin], u, v, depth_m[i], bp.no_return_is_free != 0u);
    add_representative(slot, end.xyz);
}
