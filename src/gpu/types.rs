//! `#[repr(C)]` mirrors of the structs in `shaders/shared/types.wgsl`.
//! Keep in sync: field order, sizes and padding must match the WGSL side;
//! the size assertions below fail the build if one drifts.

use bytemuck::{Pod, Zeroable};

/// One BVH2 node (32 bytes). Inner node: `count == 0`, children at
/// `first` and `first + 1`. Leaf: triangles `first .. first + count`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuBvhNode {
    pub min: [f32; 3],
    pub first: u32,
    pub max: [f32; 3],
    pub count: u32,
}

/// One triangle prepared for Möller–Trumbore (48 bytes): corner `v0` and
/// edges `e1 = v1 - v0`, `e2 = v2 - v0`, world frame, metres. `w` unused.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTriangle {
    pub v0: [f32; 4],
    pub e1: [f32; 4],
    pub e2: [f32; 4],
}

/// Pinhole camera shared by every pose of a batch (32 bytes).
/// Pixel (u, v) looks along camera-frame direction
/// `((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1)`: x right, y down, z forward.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuCamera {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
    /// Largest z-depth reported, metres; farther surfaces read as 0 (no return).
    pub max_depth_m: f32,
    /// Number of poses in the batch.
    pub pose_count: u32,
}

/// Options of `back_project.wgsl` (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuBackProjectParams {
    /// Nonzero: depth 0 means no return within range (free space up to the range).
    pub no_return_is_free: u32,
    pub _pad: [u32; 3],
}

/// Voxel map parameters (80 bytes); see `MapParams` in types.wgsl for field meanings.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMapParams {
    pub voxel_size_m: f32,
    pub fixed_per_m: f32,
    pub block_mask: u32,
    pub point_mask: u32,
    pub max_probes: u32,
    pub frame_id: u32,
    pub l_hit: i32,
    pub l_miss: i32,
    pub l_min: i32,
    pub l_max: i32,
    pub l_occ: i32,
    pub ray_count: u32,
    pub frame_origin: u32,
    pub max_ray_fixed: u32,
    pub first_ray: u32,
    pub discretize: u32,
    pub sync_frame: u32,
    pub _pad: [u32; 3],
}

/// Ray grid of `info_gain.wgsl` (48 bytes); see `GainParams` in types.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuGainParams {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
    pub max_depth_m: f32,
    pub pose_count: u32,
    pub ray_solid_angle: f32,
    pub _pad: [u32; 3],
}

/// Parameters of `map_rehash.wgsl` (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuRehashParams {
    pub old_capacity: u32,
    pub new_mask: u32,
    pub words_per_slot: u32,
    pub max_probes: u32,
    /// Nonzero: the kernel copies the data words; zero: the host copies them.
    pub copy_data: u32,
    pub _pad: [u32; 3],
}

/// Parameters of `map_gather.wgsl` (16 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuGatherParams {
    pub count: u32,
    pub words_per_slot: u32,
    pub _pad: [u32; 2],
}

const _: () = assert!(size_of::<GpuMapParams>() == 80);
const _: () = assert!(size_of::<GpuGainParams>() == 48);
const _: () = assert!(size_of::<GpuRehashParams>() == 32);
const _: () = assert!(size_of::<GpuGatherParams>() == 16);
const _: () = assert!(size_of::<GpuBvhNode>() == 32);
const _: () = assert!(size_of::<GpuBackProjectParams>() == 16);
const _: () = assert!(size_of::<GpuTriangle>() == 48);
const _: () = assert!(size_of::<GpuCamera>() == 32);

/// Each Pod mirror by its WGSL struct name, with its Rust size in bytes;
/// `tests/shaders_valid.rs` compares every size with naga's layout of the
/// struct in each kernel that declares it.
pub const WGSL_MIRRORS: &[(&str, usize)] = &[
    ("BvhNode", size_of::<GpuBvhNode>()),
    ("Triangle", size_of::<GpuTriangle>()),
    ("Camera", size_of::<GpuCamera>()),
    ("BackProjectParams", size_of::<GpuBackProjectParams>()),
    ("MapParams", size_of::<GpuMapParams>()),
    ("GainParams", size_of::<GpuGainParams>()),
    ("RehashParams", size_of::<GpuRehashParams>()),
    ("GatherParams", size_of::<GpuGatherParams>()),
];
