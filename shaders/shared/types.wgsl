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

// Voxel map parameters, 80 bytes. Keep in sync with GpuMapParams (src/gpu/types.rs).
// Coordinates: voxel v = floor(p / voxel_size_m); fixed-point q = floor(p * fixed_per_m)
// with 16 fixed units per voxel, so v = q >> 4 exactly.
struct MapParams {
    voxel_size_m: f32,
    // 16 / voxel_size_m
    fixed_per_m: f32,
    // table capacity - 1 (capacities are powers of two)
    block_mask: u32,
    point_mask: u32,
    // probes before a lookup/insert gives up (counts as overflow)
    max_probes: u32,
    // frame number stamped on touched entries (starts at 1)
    frame_id: u32,
    // log-odds updates and clamps, fixed point (1/1024)
    l_hit: i32,
    l_miss: i32,
    l_min: i32,
    l_max: i32,
    // occupied when log-odds >= l_occ
    l_occ: i32,
    // rays first_ray .. ray_count of the bound ray-end buffer are processed,
    // all of one frame
    ray_count: u32,
    // index into `origins` of that frame's sensor origin
    frame_origin: u32,
    // longest allowed ray along one axis, fixed units
    max_ray_fixed: u32,
    first_ray: u32,
    // nonzero: rays are deduplicated by end voxel per frame (OctoMap's discretize)
    discretize: u32,
    // first frame not yet copied into the CPU mirror: point slots stamped
    // before it are listed again when a ray adds to them
    sync_frame: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Ray grid of the information-gain kernel, 48 bytes. Keep in sync with GpuGainParams.
struct GainParams {
    // pinhole of the ray grid (x right, y down, z forward; z-depth parameterisation)
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    width: u32,
    height: u32,
    // rays end at this z-depth, metres
    max_depth_m: f32,
    pose_count: u32,
    // 1 / (fx * fy): solid angle of the central ray's pixel, steradians
    ray_solid_angle: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}
