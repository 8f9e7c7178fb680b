//! GPU plumbing: the shared device, kernel loading and the Pod types the
//! WGSL kernels read and write.

pub mod choice;
pub mod constants;
pub mod context;
pub mod kernel;
pub mod shaders;
pub mod types;

pub use choice::KernelOrTwin;
pub use context::{GpuContext, GpuOptions};
