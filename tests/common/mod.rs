//! Shared test helpers: the GPU context (never skipped: llvmpipe is the CI
//! adapter), small seeded inputs, and paths to the shared real meshes.
#![allow(dead_code)]

use std::path::PathBuf;

use scage::gpu::GpuContext;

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

/// A temporary folder removed on drop.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}
