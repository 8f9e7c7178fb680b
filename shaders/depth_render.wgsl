// scene → depth: ray-cast the triangle BVH for every pixel of every pose in a batch.
// CPU twin: src/sensor/depth_cpu.rs. Bindings match src/sensor/depth.rs.
// Output: z-depth in metres per pixel, 0 where nothing is hit within camera.max_depth_m.

@group(0) @binding(0) var<uniform> camera: Camera;
// world_from_camera per pose (columns: right, down, forward, position).
@group(0) @binding(1) var<storage, read> world_from_camera: array<mat4x4<f32>>;
@group(0) @binding(2) var<storage, read> bvh_nodes: array<BvhNode>;
@group(0) @binding(3) var<storage, read> bvh_triangles: array<Triangle>;
// [pose][row v][column u]
@group(0) @binding(4) var<storage, read_write> depth_m: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn render_depth(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= camera.width || gid.y >= camera.height || gid.z >= camera.pose_count {
        return;
    }
    let pose = world_from_camera[gid.z];
    let dir_cam = pixel_dir_camera(camera, gid.x, gid.y);
    let origin = pose[3].xyz;
    let dir = (pose * vec4<f32>(dir_cam, 0.0)).xyz;
    let hit = bvh_closest_hit(origin, dir, camera.max_depth_m);
    let index = (gid.z * camera.height + gid.y) * camera.width + gid.x;
    depth_m[index] = select(0.0, hit.t, hit.triangle != BVH_NO_HIT);
}
