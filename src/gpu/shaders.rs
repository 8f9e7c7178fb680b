//! Every WGSL kernel of scage with the shared snippets it is compiled with.
//! `tests/shaders_valid.rs` validates each with naga and checks that every
//! file under `shaders/` appears here.

use super::kernel::{KernelSource, SharedSnippet};

macro_rules! snippet {
    ($file:literal) => {
        SharedSnippet {
            file: $file,
            source: include_str!(concat!("../../shaders/shared/", $file)),
        }
    };
}

macro_rules! kernel {
    ($file:literal, [$($shared:expr),*]) => {
        KernelSource {
            file: $file,
            source: include_str!(concat!("../../shaders/", $file)),
            shared: &[$($shared),*],
        }
    };
}

pub static TYPES: SharedSnippet = snippet!("types.wgsl");
pub static CAMERA: SharedSnippet = snippet!("camera.wgsl");
pub static BVH: SharedSnippet = snippet!("bvh.wgsl");
pub static VOXEL: SharedSnippet = snippet!("voxel.wgsl");
pub static DDA: SharedSnippet = snippet!("dda.wgsl");
pub static HASH: SharedSnippet = snippet!("hash.wgsl");
pub static RAY_END: SharedSnippet = snippet!("ray_end.wgsl");
pub static POINT_INSERT: SharedSnippet = snippet!("point_insert.wgsl");

pub static DEPTH_RENDER: KernelSource = kernel!("depth_render.wgsl", [&TYPES, &CAMERA, &BVH]);
pub static BACK_PROJECT: KernelSource = kernel!("back_project.wgsl", [&TYPES, &CAMERA, &RAY_END]);
pub static OCCUPANCY_RAYCAST: KernelSource =
    kernel!("occupancy_raycast.wgsl", [&TYPES, &VOXEL, &DDA, &HASH]);
pub static OCCUPANCY_UPDATE: KernelSource = kernel!("occupancy_update.wgsl", [&TYPES, &VOXEL]);
pub static VOXEL_HASH: KernelSource =
    kernel!("voxel_hash.wgsl", [&TYPES, &VOXEL, &HASH, &POINT_INSERT]);
pub static MAP_FROM_DEPTH: KernelSource = kernel!(
    "map_from_depth.wgsl",
    [&TYPES, &CAMERA, &RAY_END, &VOXEL, &HASH, &POINT_INSERT]
);
pub static MAP_REHASH: KernelSource = kernel!("map_rehash.wgsl", [&TYPES, &VOXEL, &HASH]);
pub static MAP_GATHER: KernelSource = kernel!("map_gather.wgsl", []);
pub static INFO_GAIN: KernelSource = kernel!("info_gain.wgsl", [&TYPES, &VOXEL, &DDA, &HASH]);
pub static MAP_QUERY: KernelSource = kernel!("map_query.wgsl", [&TYPES, &VOXEL, &DDA, &HASH]);

/// All shared snippets, for the coverage check in tests.
pub static ALL_SHARED: &[&SharedSnippet] = &[
    &TYPES,
    &CAMERA,
    &BVH,
    &VOXEL,
    &DDA,
    &HASH,
    &RAY_END,
    &POINT_INSERT,
];

/// All kernels, in data-flow order.
pub static ALL_KERNELS: &[&KernelSource] = &[
    &DEPTH_RENDER,
    &BACK_PROJECT,
    &OCCUPANCY_RAYCAST,
    &OCCUPANCY_UPDATE,
    &VOXEL_HASH,
    &MAP_FROM_DEPTH,
    &MAP_REHASH,
    &MAP_GATHER,
    &INFO_GAIN,
    &MAP_QUERY,
];
