// scene → depth: ray-cast the triangle BVH for every pixel of every pose in a batch.
// CPU twin: render_depth_cpu in src/sim/render_cpu.rs (FlatBvh::cast_ray4). Bindings match src/sim/render.rs.
// Output: z-depth in metres per pixel, 0 where nothing is hit within camera.max_depth_m.
// One invocation per 2x2 pixel block: its four rays share one origin and are
// traversed as a packet (bvh_closest_hit4), which on llvmpipe halves the node
// fetches and loop iterations per ray compared with one ray per invocation.

@group(0) @binding(0) var<uniform> camera: Camera;
// world_from_camera per pose (columns: right, down, forward, position).
@group(0) @binding(1) var<storage, read> world_from_camera: array<mat4x4<f32>>;
@group(0) @binding(2) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(3) var<storage, read> bvh_triangles: array<Triangle>;
// [pose][row v][column u]
@group(0) @binding(4) var<storage, read_write> depth_m: array<f32>;

// The pose index is workgroup_id.z (= gid.z): uniform, so loaded once per SIMD group.
@compute @workgroup_size(8, 8, 1)
fn render_depth(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wg: vec3<u32>) {
    let u0 = 2u * gid.x;
    let v0 = 2u * gid.y;
    if u0 >= camera.width || v0 >= camera.height || wg.z >= camera.pose_count {
        return;
    }
    let pose = world_from_camera[wg.z];
    let origin = pose[3].xyz;
    // Pixels (u0, v0), (u0 + 1, v0), (u0, v0 + 1), (u0 + 1, v0 + 1); those outside the image are unused.
    let du = vec4<u32>(0u, 1u, 0u, 1u);
    let dv = vec4<u32>(0u, 0u, 1u, 1u);
    let inside = (u0 + du) < vec4<u32>(camera.width) & (v0 + dv) < vec4<u32>(camera.height);
    var d: Dirs4;
    for (var k = 0u; k < 4u; k++) {
        let dir = (pose * vec4<f32>(pixel_dir_camera(camera, u0 + du[k], v0 + dv[k]), 0.0)).xyz;
        d.x[k] = dir.x;
        d.y[k] = dir.y;
        d.z[k] = dir.z;
    }
    let t_max = select(vec4<f32>(-1.0), vec4<f32>(camera.max_depth_m), inside);
    let hit = bvh_closest_hit4(origin, d, t_max);
    let depth = select(vec4<f32>(0.0), hit.t, hit.triangle != vec4<u32>(BVH_NO_HIT));
    for (var k = 0u; k < 4u; k++) {
        if inside[k] {
            depth_m[(wg.z * camera.height + v0 + dv[k]) * camera.width + u0 + du[k]] = depth[k];
        }
    }
}
