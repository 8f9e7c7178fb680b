// depth → points for one pixel: its world-frame "ray end" in back_project.wgsl's
// format. Shared by back_project.wgsl and map_from_depth.wgsl, which thereby
// produce bit-identical ray ends. CPU twin: back_project_cpu (src/sensor/back_project.rs).
// Needs: types.wgsl, camera.wgsl.

// True for finite x: exponent bits not all ones (WGSL has no isnan/isinf).
fn is_finite_f32(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// Ray end of pixel (u, v) with depth d (metres) seen from world_from_camera `pose`:
// w = 1 a return (xyz the surface point); w = 2 no return within range (d == 0
// and `carve`; xyz at z-depth max_depth_m); w = 0 unusable (xyz = 0).
fn ray_end(cam: Camera, pose: mat4x4<f32>, u: u32, v: u32, d: f32, carve: bool) -> vec4<f32> {
    let valid = is_finite_f32(d) && d > 0.0 && d <= cam.max_depth_m;
    let free = d == 0.0 && carve;
    if !valid && !free {
        return vec4<f32>(0.0);
    }
    let z = select(cam.max_depth_m, d, valid);
    let p_cam = pixel_dir_camera(cam, u, v) * z;
    let p_world = pose * vec4<f32>(p_cam, 1.0);
    return vec4<f32>(p_world.xyz, select(f32(RAY_KIND_FREE), f32(RAY_KIND_HIT), valid));
}
