//! Every WGSL kernel of scage with the shared snippets it is compiled with.
//! `tests/shaders_valid.rs` validates each with naga, checks that every
//! file under `shaders/` appears here, and checks every entry point's
//! [`KernelLayout`] (below) against naga's reflection of the shader.

use super::kernel::{Access, KernelLayout, KernelSource, SharedSnippet};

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
pub static BLOCK_SHARDS: SharedSnippet = snippet!("block_shards.wgsl");
pub static BLOCK_VOXELS: SharedSnippet = snippet!("block_voxels.wgsl");

pub static DEPTH_RENDER: KernelSource = kernel!("depth_render.wgsl", [&TYPES, &CAMERA, &BVH]);
pub static BACK_PROJECT: KernelSource = kernel!("back_project.wgsl", [&TYPES, &CAMERA, &RAY_END]);
pub static OCCUPANCY_RAYCAST: KernelSource = kernel!(
    "occupancy_raycast.wgsl",
    [&TYPES, &VOXEL, &DDA, &HASH, &BLOCK_SHARDS, &BLOCK_VOXELS]
);
pub static OCCUPANCY_UPDATE: KernelSource =
    kernel!("occupancy_update.wgsl", [&TYPES, &VOXEL, &BLOCK_SHARDS]);
pub static VOXEL_HASH: KernelSource =
    kernel!("voxel_hash.wgsl", [&TYPES, &VOXEL, &HASH, &POINT_INSERT]);
pub static MAP_FROM_DEPTH: KernelSource = kernel!(
    "map_from_depth.wgsl",
    [&TYPES, &CAMERA, &RAY_END, &VOXEL, &HASH, &POINT_INSERT]
);
pub static MAP_REHASH: KernelSource = kernel!("map_rehash.wgsl", [&TYPES, &VOXEL, &HASH]);
pub static MAP_GATHER: KernelSource = kernel!("map_gather.wgsl", []);
pub static INFO_GAIN: KernelSource = kernel!(
    "info_gain.wgsl",
    [&TYPES, &VOXEL, &DDA, &HASH, &BLOCK_SHARDS, &BLOCK_VOXELS]
);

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
    &BLOCK_SHARDS,
    &BLOCK_VOXELS,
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
];

use Access::{Read, ReadWrite, Uniform};

macro_rules! layout {
    ($source:expr, $entry:literal, $bindings:expr) => {
        KernelLayout {
            source: &$source,
            entry_point: $entry,
            bindings: &$bindings,
        }
    };
}

/// Bindings of the block-table kernels (occupancy_raycast.wgsl, occupancy_update.wgsl);
/// the last three are voxel shards 1-3 (shared/block_shards.wgsl).
const BLOCK_TABLE: [Access; 13] = [
    Uniform, Read, Read, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite, Read, ReadWrite,
    ReadWrite, ReadWrite, ReadWrite,
];
/// Bindings of the point-store kernels (voxel_hash.wgsl).
const POINT_TABLE: [Access; 11] = [
    Uniform, Read, Read, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite,
    ReadWrite, ReadWrite,
];
/// map_from_depth.wgsl: the point-store kernels', then the depth batch's
/// camera, poses, depth and options.
const POINT_TABLE_FROM_DEPTH: [Access; 15] = [
    Uniform, Read, Read, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite,
    ReadWrite, ReadWrite, Uniform, Read, Read, Uniform,
];

pub static RENDER_DEPTH: KernelLayout = layout!(
    DEPTH_RENDER,
    "render_depth",
    [Uniform, Read, Read, Read, ReadWrite]
);
pub static BACK_PROJECT_RAYS: KernelLayout = layout!(
    BACK_PROJECT,
    "back_project",
    [Uniform, Read, Read, ReadWrite, Uniform]
);
pub static TRAVERSE_RAYS: KernelLayout = layout!(OCCUPANCY_RAYCAST, "traverse_rays", BLOCK_TABLE);
pub static TRAVERSE_UNIQUE: KernelLayout =
    layout!(OCCUPANCY_RAYCAST, "traverse_unique", BLOCK_TABLE);
pub static APPLY_FRAME: KernelLayout = layout!(OCCUPANCY_UPDATE, "apply_frame", BLOCK_TABLE);
pub static INSERT_POINTS: KernelLayout = layout!(VOXEL_HASH, "insert_points", POINT_TABLE);
pub static ACCUMULATE_POINTS: KernelLayout = layout!(VOXEL_HASH, "accumulate_points", POINT_TABLE);
pub static ACCUMULATE_UNIQUE: KernelLayout = layout!(VOXEL_HASH, "accumulate_unique", POINT_TABLE);
pub static INSERT_FROM_DEPTH: KernelLayout =
    layout!(MAP_FROM_DEPTH, "insert_from_depth", POINT_TABLE_FROM_DEPTH);
pub static ACCUMULATE_FROM_DEPTH: KernelLayout = layout!(
    MAP_FROM_DEPTH,
    "accumulate_from_depth",
    POINT_TABLE_FROM_DEPTH
);
pub static REHASH: KernelLayout = layout!(
    MAP_REHASH,
    "rehash",
    [
        Uniform, Read, Read, ReadWrite, ReadWrite, ReadWrite, ReadWrite
    ]
);
pub static GATHER: KernelLayout =
    layout!(MAP_GATHER, "gather", [Uniform, Read, Read, Read, ReadWrite]);
pub static INFO_GAIN_RAYS: KernelLayout = layout!(
    INFO_GAIN,
    "info_gain",
    [
        Uniform, Uniform, Read, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite, ReadWrite
    ]
);

/// Every kernel entry point's layout.
pub static ALL_LAYOUTS: &[&KernelLayout] = &[
    &RENDER_DEPTH,
    &BACK_PROJECT_RAYS,
    &TRAVERSE_RAYS,
    &TRAVERSE_UNIQUE,
    &APPLY_FRAME,
    &INSERT_POINTS,
    &ACCUMULATE_POINTS,
    &ACCUMULATE_UNIQUE,
    &INSERT_FROM_DEPTH,
    &ACCUMULATE_FROM_DEPTH,
    &REHASH,
    &GATHER,
    &INFO_GAIN_RAYS,
];
