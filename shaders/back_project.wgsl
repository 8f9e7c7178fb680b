// depth → points: back-project every pixel of a batch of depth images into the world frame.
// CPU twin: back_project_cpu in src/sensor/back_project.rs. Bindings match back_project_gpu there.
// Output: one vec4 per pixel (a "ray end"), world frame, metres:
//   w = 1: a return; xyz = the surface point.
//   w = 2: no return within range (depth exactly 0) and params.no_return_is_free != 0;
//          xyz = the point at z-depth max_depth_m along the pixel ray (free space up to it).
//   w = 0: no usable measurement (NaN/inf, negative, beyond range, or 0 when not carving); xyz = 0.

@group(0) @binding(0) var<uniform> camera: Camera;
@group(0) @binding(1) var<storage, read> world_from_camera: array<mat4x4<f32>>;
// [pose][row v][column u], metres
@group(0) @binding(2) var<storage, read> depth_m: array<f32>;
@group(0) @binding(3) var<storage, read_write> points_world: array<vec4<f32>>;
@group(0) @binding(4) var<uniform> params: BackProjectParams;

// The pose index is taken from workgroup_id.z (equal to gid.z, workgroups
// are 1 deep): llvmpipe then loads the pose matrix once per SIMD group
// instead of once per lane.
@compute @workgroup_size(8, 8, 1)
fn back_project(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wg: vec3<u32>) {
    if gid.x >= camera.width || gid.y >= camera.height || wg.z >= camera.pose_count {
        return;
    }
    let index = (wg.z * camera.height + gid.y) * camera.width + gid.x;
    let carve = params.no_return_is_free != 0u;
    points_world[index] = ray_end(camera, world_from_camera[wg.z], gid.x, gid.y, depth_m[index], carve);
}
