// depth → points: back-project every pixel of a batch of depth images into the world frame.
// CPU twin: back_project_cpu in src/sensor/back_project.rs. Bindings match back_project_gpu there.
// Output: one vec4 per pixel: xyz = world point (metres), w = 1 for a valid
// return, 0 for none (depth 0, NaN/inf, negative, or beyond camera.max_depth_m).

@group(0) @binding(0) var<uniform> camera: Camera;
@group(0) @binding(1) var<storage, read> world_from_camera: array<mat4x4<f32>>;
// [pose][row v][column u], metres
@group(0) @binding(2) var<storage, read> depth_m: array<f32>;
@group(0) @binding(3) var<storage, read_write> points_world: array<vec4<f32>>;

// True for finite x: exponent bits not all ones (WGSL has no isnan/isinf).
fn is_finite_f32(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

@compute @workgroup_size(8, 8, 1)
fn back_project(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= camera.width || gid.y >= camera.height || gid.z >= camera.pose_count {
        return;
    }
    let index = (gid.z * camera.height + gid.y) * camera.width + gid.x;
    let d = depth_m[index];
    let valid = is_finite_f32(d) && d > 0.0 && d <= camera.max_depth_m;
    if !valid {
        points_world[index] = vec4<f32>(0.0);
        return;
    }
    let p_cam = pixel_dir_camera(camera, gid.x, gid.y) * d;
    let p_world = world_from_camera[gid.z] * vec4<f32>(p_cam, 1.0);
    points_world[index] = vec4<f32>(p_world.xyz, 1.0);
}
