//! Which of a GPU kernel and its CPU twin does a job: the depth renderer
//! ([`crate::sim::RendererChoice`]) and the robot's map
//! ([`crate::map::MapChoice`]) choose the same way.

use super::GpuContext;

/// The GPU kernel or its CPU twin.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum KernelOrTwin {
    /// The CPU twin on a CPU rasteriser (llvmpipe), where it is faster, the
    /// GPU kernel on a hardware GPU, as Δ-Net picks flex on the former.
    #[default]
    Auto,
    Gpu,
    Cpu,
}

impl KernelOrTwin {
    /// True when the GPU kernel runs on `ctx`.
    pub fn uses_gpu(self, ctx: &GpuContext) -> bool {
        match self {
            KernelOrTwin::Auto => !ctx.is_software(),
            KernelOrTwin::Gpu => true,
            KernelOrTwin::Cpu => false,
        }
    }

    /// Which side runs on `ctx`, in words for the log (`kernel`: what the
    /// GPU side is called, e.g. "kernels").
    pub fn describe(self, ctx: &GpuContext, kernel: &str) -> String {
        match (self.uses_gpu(ctx), self) {
            (true, _) => format!("the GPU {kernel}"),
            (false, KernelOrTwin::Auto) => {
                format!("the CPU twin: on a CPU rasteriser it is faster than the {kernel}")
            }
            (false, _) => "the CPU twin".to_string(),
        }
    }
}
