//! Which Burn device runs Δ-Net. On a hardware GPU: Burn's wgpu backend on
//! scage's own wgpu device (one device shared by our kernels and Burn). When
//! the only adapter is a CPU rasteriser (llvmpipe): Burn's `flex` pure-Rust CPU
//! backend, several times faster there than wgpu-on-llvmpipe.

use burn::prelude::Device;

use crate::error::{Error, Result};
use crate::gpu::GpuContext;

/// Which Burn backend runs Δ-Net (`--nn-backend`; not wgpu's graphics backends).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
pub enum NnBackend {
    /// wgpu on a hardware GPU, else flex.
    #[default]
    Auto,
    /// Burn's pure-Rust CPU backend.
    Flex,
    /// Burn's wgpu backend on scage's GPU device.
    Wgpu,
}

/// A chosen device and a line saying what it is.
#[derive(Clone, Debug)]
pub struct ModelDevice {
    pub device: Device,
    pub description: String,
    pub backend: NnBackend,
}

/// Picks the device. `ctx` is scage's GPU context (needed for wgpu).
pub fn choose_device(ctx: Option<&GpuContext>, backend: NnBackend) -> Result<ModelDevice> {
    let wgpu = |ctx: &GpuContext| ModelDevice {
        device: ctx.burn_device(),
        description: format!("Burn wgpu on {}", ctx.describe()),
        backend: NnBackend::Wgpu,
    };
    let flex = |why: &str| ModelDevice {
        device: Device::flex(),
        description: format!(
            "Burn flex (CPU, {} threads){why}",
            rayon::current_num_threads()
        ),
        backend: NnBackend::Flex,
    };
    Ok(match (backend, ctx) {
        (NnBackend::Flex, _) => flex(""),
        (NnBackend::Wgpu, Some(ctx)) => wgpu(ctx),
        (NnBackend::Wgpu, None) => {
            return Err(Error::invalid("--backend", "wgpu needs a GPU context"));
        }
        (NnBackend::Auto, Some(ctx)) if !ctx.is_software() => wgpu(ctx),
        (NnBackend::Auto, Some(_)) => {
            flex(": the only GPU adapter is a CPU rasteriser, so the CPU backend is faster")
        }
        (NnBackend::Auto, None) => flex(""),
    })
}
