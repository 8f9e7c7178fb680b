//! Shared test helpers: the GPU context (never skipped: llvmpipe is the CI
//! adapter), small seeded inputs, and paths to the shared real meshes.
#![allow(dead_code)]

use std::path::PathBuf;

use glam::{Vec3, Vec4};
use scage::gpu::GpuContext;
use scage::map::{CpuVoxelMap, MapConfig};

/// The GPU context for tests. Panics (fails the test) when no adapter exists:
/// tests never skip for lack of a GPU; install `mesa-vulkan-drivers`.
pub fn gpu() -> GpuContext {
    match GpuContext::from_env() {
        Ok(ctx) => ctx,
        Err(e) => panic!("tests need a GPU adapter (llvmpipe is fine): {e}"),
    }
}

/// A file under `../shared/data/real/`. Under `CI` it must exist; elsewhere a
/// missing shared folder returns `None` and the caller says it skipped.
pub fn shared_real(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/real")
        .join(rel);
    if p.exists() {
        Some(p)
    } else if std::env::var_os("CI").is_some() {
        panic!("{} is missing; CI must provide ../shared", p.display());
    } else {
        eprintln!(
            "skipping: {} not found (../shared is absent outside CI)",
            p.display()
        );
        None
    }
}

/// A small Δ-Net on flex with every stage (serialization, xCPE, attention,
/// pooling, latent, unpooling, head) and a non-zero head, so Δ is not
/// trivially 0 (the shipped initialisation zeroes the head).
pub fn small_model_on_flex() -> (
    scage::anomaly::delta_net::DeltaNet,
    scage::anomaly::delta_net::DeltaNetConfig,
) {
    let cfg = scage::anomaly::delta_net::DeltaNetConfig::new(
        vec![16, 32, 512],
        vec![1, 1, 1],
        vec![1, 1],
        vec![2, 4, 8],
    )
    .with_patch_size(16);
    let flex = burn::prelude::Device::flex();
    let mut model = cfg.init_seeded(3, &flex);
    let hidden = model.head_out.weight.dims()[0];
    model.head_out = burn::nn::LinearConfig::new(hidden, 3).init(&flex);
    (model, cfg)
}

/// A temporary folder removed on drop.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// The CPU twin's map of `ends`, integrated frame by frame: `ends` holds
/// `origins.len()` frames of equal length, frame `f` seen from `origins[f]`.
pub fn cpu_map(config: MapConfig, ends: &[Vec4], origins: &[Vec3]) -> CpuVoxelMap {
    let mut map = CpuVoxelMap::new(config).unwrap();
    let per = ends.len() / origins.len();
    for (f, o) in origins.iter().enumerate() {
        map.integrate_frame(&ends[f * per..(f + 1) * per], *o)
            .unwrap();
    }
    map
}

/// Asserts two maps are equal: observed voxel states, P̃ sums, raw block words.
pub fn assert_same_map(gpu: &CpuVoxelMap, cpu: &CpuVoxelMap) {
    let (g, c) = (gpu.observed_voxels(), cpu.observed_voxels());
    assert_eq!(g.len(), c.len(), "observed voxel counts differ");
    assert!(g == c, "voxel states differ");
    let mut gk: Vec<_> = gpu
        .point_entries()
        .map(|(k, v)| (k.to_array(), *v))
        .collect();
    let mut ck: Vec<_> = cpu
        .point_entries()
        .map(|(k, v)| (k.to_array(), *v))
        .collect();
    gk.sort_by_key(|(k, _)| *k);
    ck.sort_by_key(|(k, _)| *k);
    assert_eq!(gk.len(), ck.len(), "point store sizes differ");
    if let Some((g, c)) = gk.iter().zip(&ck).find(|(g, c)| g != c) {
        panic!("point stores differ: gpu {g:?} cpu {c:?}");
    }
    // Raw words too (log-odds values, not just states).
    for (b, words) in cpu.block_words() {
        let gw = gpu.words_of_block(b).expect("block missing on GPU");
        assert_eq!(&gw[..], &words[..], "block {b} words differ");
    }
}
