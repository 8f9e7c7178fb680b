//! The one GPU context of a process: instance, adapter, device and queue.
//!
//! It is created once (usually by the CLI) and passed down as `&GpuContext`.
//! The device is requested with the adapter's full limits and features, the
//! same way Burn's wgpu runtime requests its own, so the Δ-Net can later run
//! on this very device.

use crate::error::{Error, Result};

/// Environment variable naming the adapter to use (case-insensitive substring of its name).
pub const ADAPTER_ENV: &str = "SCAGE_ADAPTER";
/// Environment variable naming the backend(s): `vulkan`, `gl`, `metal`, `dx12` (comma separated).
pub const BACKEND_ENV: &str = "SCAGE_BACKEND";

/// How to choose an adapter. `None` fields mean "decide automatically".
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Case-insensitive substring of the adapter name, e.g. `"llvmpipe"` or `"nvidia"`.
    pub adapter: Option<String>,
    /// Backends to consider. Default: Vulkan/Metal/DX12, then GL if none of those has an adapter.
    pub backends: Option<wgpu::Backends>,
}

impl GpuOptions {
    /// Options from [`ADAPTER_ENV`] and [`BACKEND_ENV`]; invalid backend names are an error.
    pub fn from_env() -> Result<Self> {
        let adapter = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.is_empty());
        let backends = match std::env::var(BACKEND_ENV) {
            Ok(s) if !s.is_empty() => {
                Some(parse_backends(&s).map_err(|e| Error::invalid(BACKEND_ENV, e))?)
            }
            _ => None,
        };
        Ok(Self { adapter, backends })
    }

    /// Overrides fields with explicitly given values (CLI flags win over env vars).
    pub fn with_overrides(
        mut self,
        adapter: Option<String>,
        backends: Option<String>,
    ) -> Result<Self> {
        if let Some(a) = adapter {
            self.adapter = Some(a);
        }
        if let Some(b) = backends {
            self.backends = Some(parse_backends(&b).map_err(|e| Error::invalid("--backend", e))?);
        }
        Ok(self)
    }
}

/// Parses `vulkan,gl` style backend lists.
pub fn parse_backends(s: &str) -> std::result::Result<wgpu::Backends, String> {
    let mut out = wgpu::Backends::empty();
    for part in s.split(',').map(|p| p.trim().to_ascii_lowercase()) {
        out |= match part.as_str() {
            "vulkan" | "vk" => wgpu::Backends::VULKAN,
            "gl" | "gles" | "opengl" => wgpu::Backends::GL,
            "metal" => wgpu::Backends::METAL,
            "dx12" | "d3d12" => wgpu::Backends::DX12,
            "all" => wgpu::Backends::all() - wgpu::Backends::BROWSER_WEBGPU,
            other => {
                return Err(format!(
                    "unknown backend {other:?}; expected vulkan, gl, metal, dx12 or all"
                ));
            }
        };
    }
    Ok(out)
}

/// The shared GPU state. Cheap to borrow, never global.
pub struct GpuContext {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    /// Burn's view of the same device, registered on first use.
    burn: std::sync::OnceLock<burn::prelude::Device>,
    /// One compiled shader module per WGSL file, shared by its entry points.
    shader_modules: std::sync::Mutex<std::collections::HashMap<&'static str, wgpu::ShaderModule>>,
}

impl GpuContext {
    /// Picks an adapter per `options`, preferring hardware GPUs over software
    /// rasterisers (llvmpipe), and creates its device.
    pub fn new(options: &GpuOptions) -> Result<Self> {
        let (instance, adapter) = choose_adapter(options)?;
        let info = adapter.get_info();
        let required_limits = adapter.limits();
        // Everything the adapter offers (as Burn's wgpu runtime asks for), except
        // mappable primary buffers and experimental features.
        let required_features = adapter.features()
            - wgpu::Features::MAPPABLE_PRIMARY_BUFFERS
            - wgpu::Features::all_experimental_mask();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("scage"),
            required_features,
            required_limits,
            memory_hints: wgpu::MemoryHints::MemoryUsage,
            ..Default::default()
        }))
        .map_err(|e| Error::gpu(format!("creating a device on {}", info.name), e))?;
        device.on_uncaptured_error(std::sync::Arc::new(|e| {
            eprintln!("scage: uncaptured GPU error: {e}");
        }));
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
            info,
            burn: std::sync::OnceLock::new(),
            shader_modules: Default::default(),
        })
    }

    /// Same as [`GpuContext::new`] with options from the environment.
    pub fn from_env() -> Result<Self> {
        Self::new(&GpuOptions::from_env()?)
    }

    /// The shader module of `file`, made by `create` on first use and shared
    /// by every kernel of that file afterwards.
    pub fn shader_module(
        &self,
        file: &'static str,
        create: impl FnOnce() -> wgpu::ShaderModule,
    ) -> wgpu::ShaderModule {
        let mut modules = self
            .shader_modules
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        modules.entry(file).or_insert_with(create).clone()
    }

    /// True for CPU rasterisers such as llvmpipe/lavapipe.
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// True where the kernels' float arithmetic equals their CPU twins' bit
    /// for bit: lavapipe (llvmpipe through Vulkan) compiles naga's SPIR-V
    /// without fusing `a * b + c` into one rounding, and the twins sum in the
    /// kernels' order. Through GL the same llvmpipe gets naga's GLSL, which
    /// its compiler may fuse (a back-projected point then differs by one
    /// ulp), and hardware compilers round as they like; tests compare those
    /// within a tolerance.
    pub fn float_exact_twins(&self) -> bool {
        self.is_software() && self.info.backend == wgpu::Backend::Vulkan
    }

    /// One line naming the adapter, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) [Vulkan, Cpu]`.
    pub fn describe(&self) -> String {
        describe_adapter(&self.info)
    }

    /// This device as a Burn (wgpu backend) device, so Δ-Net runs on the same
    /// wgpu device as scage's kernels. Registered with Burn once per context.
    pub fn burn_device(&self) -> burn::prelude::Device {
        self.burn
            .get_or_init(|| {
                use burn::backend::wgpu::{RuntimeOptions, WgpuSetup, init_device};
                let setup = WgpuSetup {
                    instance: self.instance.clone(),
                    adapter: self.adapter.clone(),
                    device: self.device.clone(),
                    queue: self.queue.clone(),
                    backend: self.info.backend,
                };
                burn::prelude::Device::new(init_device(setup, RuntimeOptions::default()))
            })
            .clone()
    }

    /// Largest storage buffer binding this device accepts, in bytes.
    pub fn max_storage_binding(&self) -> u64 {
        self.device.limits().max_storage_buffer_binding_size
    }
}

/// One line describing an adapter.
pub fn describe_adapter(info: &wgpu::AdapterInfo) -> String {
    format!("{} [{:?}, {:?}]", info.name, info.backend, info.device_type)
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let device = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (device, backend)
}

fn make_instance(backends: wgpu::Backends) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    // Validation layers are rarely installed and slow llvmpipe down; WGPU_DEBUG still turns them on.
    desc.flags = wgpu::InstanceFlags::empty().with_env();
    wgpu::Instance::new(desc)
}

/// All adapters visible on the given backends (default: every native backend).
pub fn list_adapters(backends: Option<wgpu::Backends>) -> Vec<wgpu::AdapterInfo> {
    let backends = backends.unwrap_or(wgpu::Backends::all() - wgpu::Backends::BROWSER_WEBGPU);
    let instance = make_instance(backends);
    pollster::block_on(instance.enumerate_adapters(backends))
        .iter()
        .map(|a| a.get_info())
        .collect()
}

fn choose_adapter(options: &GpuOptions) -> Result<(wgpu::Instance, wgpu::Adapter)> {
    // Try the primary native backends first; GL (EGL) only when they have nothing,
    // unless the user named backends explicitly.
    let attempts: Vec<wgpu::Backends> = match options.backends {
        Some(b) => vec![b],
        None => vec![
            wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12,
            wgpu::Backends::GL,
        ],
    };
    let mut seen = Vec::new();
    for backends in attempts {
        let instance = make_instance(backends);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        seen.extend(adapters.iter().map(|a| describe_adapter(&a.get_info())));
        if let Some(wanted) = &options.adapter {
            let needle = wanted.to_ascii_lowercase();
            adapters.retain(|a| a.get_info().name.to_ascii_lowercase().contains(&needle));
        }
        adapters.sort_by_key(|a| rank(&a.get_info()));
        if let Some(adapter) = adapters.into_iter().next() {
            return Ok((instance, adapter));
        }
    }
    match &options.adapter {
        Some(wanted) if !seen.is_empty() => Err(Error::AdapterNotFound {
            wanted: wanted.clone(),
            source_of_choice: format!("--adapter or {ADAPTER_ENV}"),
            available: seen.join("; "),
        }),
        _ => Err(Error::NoAdapter {
            details: match options.backends {
                Some(b) => format!("backends {b:?}"),
                None => "tried Vulkan, Metal, DX12 and GL".into(),
            },
        }),
    }
}
