// Pinhole ray generation. Keep in sync with Intrinsics::ray_dir_camera (src/sensor/camera.rs).
// Needs: types.wgsl.

// Camera-frame direction of pixel (u, v), scaled so that its z component is 1:
// the ray parameter t along it is then the z-depth in metres.
fn pixel_dir_camera(cam: Camera, u: u32, v: u32) -> vec3<f32> {
    return vec3<f32>(
        (f32(u) + 0.5 - cam.cx) / cam.fx,
        (f32(v) + 0.5 - cam.cy) / cam.fy,
        1.0,
    );
}
