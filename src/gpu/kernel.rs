//! Loading WGSL kernels (with their shared prelude), explicit bind-group
//! layouts, and typed upload/readback buffers.

use bytemuck::Pod;
use wgpu::util::DeviceExt;

use super::GpuContext;
use crate::error::{Error, Result};

/// A shared WGSL snippet from `shaders/shared/`.
pub struct SharedSnippet {
    pub file: &'static str,
    pub source: &'static str,
}

/// A kernel's WGSL file plus the shared snippets it needs, in order.
pub struct KernelSource {
    /// File name under `shaders/`, e.g. `depth_render.wgsl`.
    pub file: &'static str,
    pub source: &'static str,
    pub shared: &'static [&'static SharedSnippet],
}

impl KernelSource {
    /// The complete module text handed to naga/wgpu: shared snippets, then the kernel.
    pub fn full_source(&self) -> String {
        let mut s = super::constants::wgsl_prelude();
        for snippet in self.shared {
            s.push_str(&format!("// ---- shared/{} ----\n", snippet.file));
            s.push_str(snippet.source);
            s.push('\n');
        }
        s.push_str(&format!("// ---- {} ----\n", self.file));
        s.push_str(self.source);
        s
    }

    /// Parses and validates the module with naga, returning a readable error.
    pub fn validate(&self) -> Result<naga::Module> {
        Ok(self.validate_with_info()?.0)
    }

    /// [`KernelSource::validate`], also returning naga's analysis of the
    /// module (which globals each entry point uses).
    pub fn validate_with_info(&self) -> Result<(naga::Module, naga::valid::ModuleInfo)> {
        let text = self.full_source();
        let module = naga::front::wgsl::parse_str(&text).map_err(|e| {
            Error::gpu(
                format!("parsing shaders/{}", self.file),
                e.emit_to_string(&text),
            )
        })?;
        let info = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .map_err(|e| {
            Error::gpu(
                format!("validating shaders/{}", self.file),
                e.emit_to_string(&text),
            )
        })?;
        Ok((module, info))
    }
}

/// A kernel entry point and the buffers it binds: group 0, bindings 0.. in
/// order. Every layout is checked against naga's reflection of its shader
/// when the kernel is created (and for all of them in `tests/shaders_valid.rs`).
pub struct KernelLayout {
    pub source: &'static KernelSource,
    pub entry_point: &'static str,
    pub bindings: &'static [Access],
}

impl KernelLayout {
    /// Checks the declared bindings against the shader (see [`check_bindings`]).
    pub fn check(&self) -> Result<naga::Module> {
        let (module, info) = self.source.validate_with_info()?;
        check_bindings(&module, &info, self)?;
        Ok(module)
    }
}

/// The access a WGSL global variable needs, or `None` for non-buffer globals.
fn wgsl_access(space: naga::AddressSpace) -> Option<Access> {
    match space {
        naga::AddressSpace::Uniform => Some(Access::Uniform),
        naga::AddressSpace::Storage { access } => {
            Some(if access.contains(naga::StorageAccess::STORE) {
                Access::ReadWrite
            } else {
                Access::Read
            })
        }
        _ => None,
    }
}

/// Compares `layout` with the shader: the entry point exists; every buffer
/// the module declares is in group 0; each one the entry point uses is
/// declared in `layout.bindings` at its binding index with the same access
/// (uniform, read-only or read-write storage); and every buffer the module
/// declares at an index the layout lists has the layout's access. A
/// mismatch is an error naming the file, entry point and binding.
pub fn check_bindings(
    module: &naga::Module,
    info: &naga::valid::ModuleInfo,
    layout: &KernelLayout,
) -> Result<()> {
    let file = layout.source.file;
    let entry = layout.entry_point;
    let fail =
        |problem: String| Error::gpu(format!("bindings of shaders/{file} ({entry})"), problem);
    let index = module
        .entry_points
        .iter()
        .position(|e| e.name == entry)
        .ok_or_else(|| fail("no such entry point".into()))?;
    let uses = info.get_entry_point(index);
    for (handle, var) in module.global_variables.iter() {
        let (Some(binding), Some(access)) = (&var.binding, wgsl_access(var.space)) else {
            continue;
        };
        let name = var.name.as_deref().unwrap_or("?");
        if binding.group != 0 {
            return Err(fail(format!(
                "`{name}` is in group {}, expected 0",
                binding.group
            )));
        }
        let used = !uses[handle].is_empty();
        match layout.bindings.get(binding.binding as usize) {
            Some(declared) if *declared != access => {
                return Err(fail(format!(
                    "binding {} (`{name}`) is {access:?} in the shader, {declared:?} in the layout",
                    binding.binding
                )));
            }
            None if used => {
                return Err(fail(format!(
                    "binding {} (`{name}`) is used but the layout declares only {}",
                    binding.binding,
                    layout.bindings.len()
                )));
            }
            _ => {}
        }
    }
    Ok(())
}

/// How a kernel binds one buffer. Bindings are numbered 0.. in group 0, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    Read,
    ReadWrite,
}

/// A compiled compute pipeline with its explicit bind-group layout.
pub struct Kernel {
    pub name: &'static str,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    bindings: Vec<Access>,
}

impl Kernel {
    /// Compiles the layout's entry point after checking its bindings against
    /// the shader; GPU validation errors become [`Error::Gpu`].
    pub fn new(ctx: &GpuContext, kernel_layout: &KernelLayout) -> Result<Self> {
        kernel_layout.check()?;
        let (source, entry_point, bindings) = (
            kernel_layout.source,
            kernel_layout.entry_point,
            kernel_layout.bindings,
        );
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .enumerate()
            .map(|(i, access)| wgpu::BindGroupLayoutEntry {
                binding: i as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match access {
                        Access::Uniform => wgpu::BufferBindingType::Uniform,
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(source.file),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(source.file),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(source.file),
            source: wgpu::ShaderSource::Wgsl(source.full_source().into()),
        };
        // Bounds and division checks stay on. Loop bounding (a 64-bit counter
        // naga adds to every loop, paid per iteration of the BVH and DDA hot
        // loops) is off: it only guards against infinite loops.
        let checks = wgpu::ShaderRuntimeChecks {
            force_loop_bounding: false,
            ..wgpu::ShaderRuntimeChecks::checked()
        };
        // SAFETY: `create_shader_module_trusted` requires that the shaders loop
        // forever nowhere, as loop bounding is disabled. Every loop in
        // `shaders/` is bounded: BVH traversal pops a finite stack of a
        // finite tree, DDA walks count down per-axis crossings, hash probes
        // and CAS retries have fixed limits, and the rest are counted `for`
        // loops over uniform bounds.
        let module = ctx.shader_module(source.file, || unsafe {
            device.create_shader_module_trusted(desc, checks)
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry_point),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some(entry_point),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(Error::gpu(
                format!("compiling shaders/{} ({entry_point})", source.file),
                err,
            ));
        }
        Ok(Self {
            name: entry_point,
            pipeline,
            layout,
            bindings: bindings.to_vec(),
        })
    }

    /// Records one dispatch of `workgroups` with `buffers` bound at 0.. in order.
    pub fn record(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        buffers: &[&wgpu::Buffer],
        workgroups: [u32; 3],
    ) {
        assert_eq!(
            buffers.len(),
            self.bindings.len(),
            "kernel {} binds {} buffers",
            self.name,
            self.bindings.len()
        );
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.name),
            layout: &self.layout,
            entries: &entries,
        });
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(self.name),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
    }
}

/// Number of workgroups of size `group` needed to cover `n` items.
pub fn groups(n: u32, group: u32) -> u32 {
    n.div_ceil(group)
}

/// Checks a storage binding's size against the device limit, naming what it holds.
pub fn check_binding_size(ctx: &GpuContext, what: &str, bytes: u64) -> Result<()> {
    let max = ctx.max_storage_binding();
    if bytes > max {
        return Err(Error::gpu(
            what,
            format!(
                "needs a {bytes}-byte buffer but this adapter allows at most {max} bytes per binding; \
                 use smaller batches"
            ),
        ));
    }
    Ok(())
}

/// A storage buffer initialised from `data` (at least 16 bytes, so empty inputs still bind).
pub fn storage_from<T: Pod>(ctx: &GpuContext, label: &str, data: &[T]) -> Result<wgpu::Buffer> {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    check_binding_size(ctx, label, bytes.len() as u64)?;
    let mut padded;
    let contents = if bytes.len() < 16 {
        padded = bytes.to_vec();
        padded.resize(16, 0);
        &padded[..]
    } else {
        bytes
    };
    Ok(ctx
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        }))
}

/// A zero-filled storage buffer of `bytes` bytes (rounded up to 16).
pub fn storage_zeroed(ctx: &GpuContext, label: &str, bytes: u64) -> Result<wgpu::Buffer> {
    check_binding_size(ctx, label, bytes)?;
    Ok(ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16).next_multiple_of(16),
        usage: wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    }))
}

/// A uniform buffer holding `value`.
pub fn uniform_from<T: Pod>(ctx: &GpuContext, label: &str, value: &T) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::bytes_of(value),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        })
}

/// A readback staging buffer (and optionally a storage buffer feeding it),
/// kept between calls and grown on demand: per-frame readbacks of megabytes
/// then pay neither fresh allocations (page faults, wgpu's zero-fill) nor a
/// copy into a `Vec`.
#[derive(Default)]
pub struct Readback {
    storage: Option<wgpu::Buffer>,
    staging: Option<wgpu::Buffer>,
}

fn fits(buffer: &Option<wgpu::Buffer>, bytes: u64) -> bool {
    buffer.as_ref().is_some_and(|b| b.size() >= bytes)
}

impl Readback {
    /// The storage buffer, at least `bytes` long (contents undefined after growth).
    pub fn storage(&mut self, ctx: &GpuContext, label: &str, bytes: u64) -> Result<&wgpu::Buffer> {
        let bytes = bytes.max(16).next_multiple_of(16);
        if !fits(&self.storage, bytes) {
            self.storage = Some(storage_zeroed(ctx, label, bytes.next_power_of_two())?);
        }
        Ok(self.storage.as_ref().expect("just created"))
    }

    /// The staging buffer (MAP_READ | COPY_DST), at least `bytes` long.
    pub fn staging(&mut self, ctx: &GpuContext, bytes: u64) -> &wgpu::Buffer {
        let bytes = bytes.max(16).next_multiple_of(16);
        if !fits(&self.staging, bytes) {
            self.staging = Some(ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: bytes.next_power_of_two(),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        self.staging.as_ref().expect("just created")
    }

    /// Submits `encoder`, then calls `f` on the first `len` elements of the
    /// storage buffer, read in place from the mapped staging buffer.
    pub fn submit_and_read_with<T: Pod, R>(
        &mut self,
        ctx: &GpuContext,
        mut encoder: wgpu::CommandEncoder,
        len: usize,
        f: impl FnOnce(&[T]) -> R,
    ) -> Result<R> {
        let bytes = (len * size_of::<T>()) as u64;
        let copy = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        if bytes > 0 {
            let storage = self
                .storage
                .clone()
                .filter(|s| s.size() >= copy)
                .expect("storage() sized the buffer before this readback");
            let staging = self.staging(ctx, copy);
            encoder.copy_buffer_to_buffer(&storage, 0, staging, 0, copy);
        }
        self.submit_and_map_with(ctx, encoder, len, f)
    }

    /// Submits `encoder` (which fills the staging buffer), then calls `f` on
    /// the staging buffer's first `len` elements, read in place.
    pub fn submit_and_map_with<T: Pod, R>(
        &self,
        ctx: &GpuContext,
        encoder: wgpu::CommandEncoder,
        len: usize,
        f: impl FnOnce(&[T]) -> R,
    ) -> Result<R> {
        let bytes = (len * size_of::<T>()) as u64;
        ctx.queue.submit([encoder.finish()]);
        let Some(staging) = self.staging.as_ref().filter(|_| bytes > 0) else {
            return Ok(f(&[]));
        };
        assert!(
            bytes <= staging.size(),
            "readback of {bytes} bytes from a {}-byte buffer",
            staging.size()
        );
        read_mapped(ctx, staging, bytes, f)
    }
}

/// Submits `encoder` and copies the first `len` elements of `buffer` back to the CPU.
pub fn submit_and_read<T: Pod>(
    ctx: &GpuContext,
    mut encoder: wgpu::CommandEncoder,
    buffer: &wgpu::Buffer,
    len: usize,
) -> Result<Vec<T>> {
    let bytes = (len * size_of::<T>()) as u64;
    if bytes == 0 {
        ctx.queue.submit([encoder.finish()]);
        return Ok(Vec::new());
    }
    let staging_size = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
    let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: staging_size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, staging_size);
    ctx.queue.submit([encoder.finish()]);
    read_mapped(ctx, &staging, bytes, |data: &[T]| data.to_vec())
}

/// Waits for the GPU, maps the first `bytes` of `staging` and calls `f` on
/// them as `T`s, then unmaps.
fn read_mapped<T: Pod, R>(
    ctx: &GpuContext,
    staging: &wgpu::Buffer,
    bytes: u64,
    f: impl FnOnce(&[T]) -> R,
) -> Result<R> {
    let slice = staging.slice(..bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT));
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| Error::gpu("waiting for the GPU", e))?;
    rx.recv()
        .map_err(|e| Error::gpu("reading back a buffer", e))?
        .map_err(|e| Error::gpu("mapping a readback buffer", e))?;
    let result = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| Error::gpu("mapping a readback buffer", e))?;
        f(bytemuck::cast_slice::<u8, T>(&view[..bytes as usize]))
    };
    staging.unmap();
    Ok(result)
}

/// A fresh command encoder.
pub fn encoder(ctx: &GpuContext, label: &str) -> wgpu::CommandEncoder {
    ctx.device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) })
}
