// Shared structs. Keep in sync with src/gpu/types.rs (field order, sizes, padding).

// One BVH2 node, 32 bytes. Inner: count == 0, children at first and first + 1.
// Leaf: triangles first .. first + count.
struct BvhNode {
    min: vec3<f32>,
    first: u32,
    max: vec3<f32>,
    count: u32,
}

// Möller–Trumbore-ready triangle, 48 bytes: v0 and edges e1 = v1 - v0, e2 = v2 - v0 (w unused).
struct Triangle {
    v0: vec4<f32>,
    e1: vec4<f32>,
    e2: vec4<f32>,
}

// Pinhole camera shared by a batch of poses, 32 bytes.
// Camera frame: x right, y down, z forward; pixel (u, v) looks along
// ((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1).
struct Camera {
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    width: u32,
    height: u32,
    max_depth_m: f32,
    pose_count: u32,
}

// Options of back_project.wgsl, 16 bytes.
struct BackProjectParams {
    // Nonzero: depth 0 means "no return within range" and yields a free-space ray end (w = 2).
    no_return_is_free: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}
