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

pub static DEPTH_RENDER: KernelSource = kernel!("depth_render.wgsl", [&TYPES, &CAMERA, &BVH]);
pub static BACK_PROJECT: KernelSource = kernel!("back_project.wgsl", [&TYPES, &CAMERA]);

/// All shared snippets, for the coverage check in tests.
pub static ALL_SHARED: &[&SharedSnippet] = &[&TYPES, &CAMERA, &BVH];

/// All kernels, in data-flow order.
pub static ALL_KERNELS: &[&KernelSource] = &[&DEPTH_RENDER, &BACK_PROJECT];
