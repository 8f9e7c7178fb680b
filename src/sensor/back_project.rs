//! depth → points: back-projection of depth images into world-frame points,
//! on the GPU (`shaders/back_project.wgsl`) and its CPU twin.
//!
//! Output convention (both twins): one "ray end" `[x, y, z, w]` per pixel,
//! world frame, metres:
//! - `w = 1` ([`RAY_HIT`]): a return, xyz = the surface point;
//! - `w = 2` ([`RAY_FREE`]): depth exactly 0 read as "no return within range"
//!   (only when `no_return_is_free`), xyz = the point at z-depth `max_depth_m`;
//! - `w = 0`: no usable measurement (NaN/inf, negative, beyond range, or 0 when
//!   not carving), xyz = 0.
//!
//! Rendered frames use 0 for "nothing within range", so they carve free space;
//! real sensors use 0 or NaN for failed measurements, so they should not.
//! Invalid values are data, not errors.

use glam::{Vec3, Vec4};

use super::camera::validate_world_from_camera;
use super::depth::DepthImage;
use crate::error::{Error, Result};
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::types::GpuBackProjectParams;
use crate::gpu::{GpuContext, shaders};

fn check_frames(frames: &[DepthImage]) -> Result<()> {
    for (i, f) in frames.iter().enumerate() {
        f.intrinsics.validate()?;
        validate_world_from_camera(&f.world_from_camera, &format!("frame {i}"))?;
        if f.depth_m.len() != f.intrinsics.pixel_count() {
            return Err(Error::invalid(
                format!("frame {i} depth"),
                format!(
                    "{} values for a {}x{} image",
                    f.depth_m.len(),
                    f.intrinsics.width,
                    f.intrinsics.height
                ),
            ));
        }
        if f.intrinsics != frames[0].intrinsics {
            return Err(Error::invalid(
                format!("frame {i}"),
                "all frames of a batch must share intrinsics",
            ));
        }
    }
    Ok(())
}

/// `w` of a ray end that hit a surface.
pub const RAY_HIT: f32 = crate::gpu::constants::RAY_KIND_HIT as f32;
/// `w` of a ray end with no return: free space up to the sensor range.
pub const RAY_FREE: f32 = crate::gpu::constants::RAY_KIND_FREE as f32;

/// True when `d` is a usable return for a sensor of range `max_depth_m`.
pub fn is_valid_depth(d: f32, max_depth_m: f32) -> bool {
    d.is_finite() && d > 0.0 && d <= max_depth_m
}

/// CPU twin of `back_project.wgsl`: all frames' ray ends, frame-major.
pub fn back_project_cpu(frames: &[DepthImage], no_return_is_free: bool) -> Result<Vec<Vec4>> {
    check_frames(frames)?;
    let mut out = Vec::with_capacity(frames.iter().map(|f| f.depth_m.len()).sum());
    for f in frames {
        let k = &f.intrinsics;
        for v in 0..k.height {
            for u in 0..k.width {
                let d = f.depth_m[(v * k.width + u) as usize];
                let valid = is_valid_depth(d, k.max_depth_m);
                let carve = d == 0.0 && no_return_is_free;
                out.push(if valid || carve {
                    let z = if valid { d } else { k.max_depth_m };
                    let p_cam = k.ray_dir_camera(u, v) * z;
                    let w = if valid { RAY_HIT } else { RAY_FREE };
                    world_point(&f.world_from_camera, p_cam).extend(w)
                } else {
                    Vec4::ZERO
                });
            }
        }
    }
    Ok(out)
}

/// `world_from_camera · (p, 1)`, summed in the order Mesa lowers the
/// kernel's `pose * vec4(p, 1.0)` (SPIR-V's matrix × vector, last column
/// first, no fused multiply-add): on llvmpipe the twin's ray ends are then
/// bit-identical to the kernel's (glam's `transform_point3` sums the other
/// way and differs in the last bit for most pixels), so a map integrated
/// by the CPU twin from CPU ray ends equals the GPU map.
fn world_point(world_from_camera: &glam::Mat4, p: Vec3) -> Vec3 {
    let m = world_from_camera;
    let (c0, c1, c2, c3) = (m.x_axis, m.y_axis, m.z_axis, m.w_axis);
    (c0 * p.x + (c1 * p.y + (c2 * p.z + c3))).truncate()
}

/// The valid points of `back_project_*` output.
pub fn valid_points(points: &[Vec4]) -> Vec<Vec3> {
    points
        .iter()
        .filter(|p| p.w > 0.5)
        .map(|p| p.truncate())
        .collect()
}

/// GPU back-projection; compiles its kernel once.
pub struct BackProjector {
    kernel: Kernel,
}

impl BackProjector {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Self {
            kernel: Kernel::new(ctx, &shaders::BACK_PROJECT_RAYS)?,
        })
    }

    /// All frames' ray ends, frame-major (same layout as [`back_project_cpu`]).
    pub fn run(
        &self,
        ctx: &GpuContext,
        frames: &[DepthImage],
        no_return_is_free: bool,
    ) -> Result<Vec<Vec4>> {
        let (points, len) = self.run_on_gpu(ctx, frames, no_return_is_free)?;
        let raw: Vec<[f32; 4]> =
            kernel::submit_and_read(ctx, kernel::encoder(ctx, "read ray ends"), &points, len)?;
        Ok(raw.into_iter().map(Vec4::from).collect())
    }

    /// Like [`BackProjector::run`] but leaves the ray ends on the GPU (for the map).
    /// Returns the buffer and its number of `vec4` entries.
    pub fn run_on_gpu(
        &self,
        ctx: &GpuContext,
        frames: &[DepthImage],
        no_return_is_free: bool,
    ) -> Result<(wgpu::Buffer, usize)> {
        self.run_into(
            ctx,
            frames,
            no_return_is_free,
            &mut kernel::Readback::default(),
        )
    }

    /// Like [`BackProjector::run_on_gpu`], writing into `out`'s storage
    /// buffer (grown if needed; kept between frames, so per-frame
    /// integration allocates nothing).
    pub fn run_into(
        &self,
        ctx: &GpuContext,
        frames: &[DepthImage],
        no_return_is_free: bool,
        out: &mut kernel::Readback,
    ) -> Result<(wgpu::Buffer, usize)> {
        let Some(batch) = self.upload(ctx, frames, no_return_is_free, out)? else {
            return Ok((out.storage(ctx, "ray ends", 16)?.clone(), 0));
        };
        let mut enc = kernel::encoder(ctx, "back_project");
        self.kernel.record(
            ctx,
            &mut enc,
            &[
                &batch.camera,
                &batch.poses,
                &batch.depth,
                &batch.ends,
                &batch.params,
            ],
            [
                kernel::groups(batch.width, 8),
                kernel::groups(batch.height, 8),
                frames.len() as u32,
            ],
        );
        ctx.queue.submit([enc.finish()]);
        Ok((batch.ends, batch.len))
    }

    /// Checks `frames` and uploads them for a back-projection pass (this
    /// one's, or one fused into the map's, `map_from_depth.wgsl`); `None` for
    /// no frames. The ray-end buffer is `out`'s storage, not yet written.
    pub fn upload(
        &self,
        ctx: &GpuContext,
        frames: &[DepthImage],
        no_return_is_free: bool,
        out: &mut kernel::Readback,
    ) -> Result<Option<DepthBatch>> {
        check_frames(frames)?;
        let Some(first) = frames.first() else {
            return Ok(None);
        };
        let k = first.intrinsics;
        let n = frames.len();
        let camera = kernel::uniform_from(ctx, "camera", &k.to_gpu(n as u32));
        let poses: Vec<[f32; 16]> = frames
            .iter()
            .map(|f| f.world_from_camera.to_cols_array())
            .collect();
        let depth: Vec<f32> = frames
            .iter()
            .flat_map(|f| f.depth_m.iter().copied())
            .collect();
        let poses = kernel::storage_from(ctx, "poses", &poses)?;
        let depth_buf = kernel::storage_from(ctx, "depth", &depth)?;
        let ends = out
            .storage(ctx, "ray ends", depth.len() as u64 * 16)?
            .clone();
        let params = kernel::uniform_from(
            ctx,
            "back_project params",
            &GpuBackProjectParams {
                no_return_is_free: no_return_is_free as u32,
                _pad: [0; 3],
            },
        );
        Ok(Some(DepthBatch {
            camera,
            poses,
            depth: depth_buf,
            params,
            ends,
            len: depth.len(),
            width: k.width,
            height: k.height,
        }))
    }
}

/// Depth frames on the GPU, with what back-projecting them needs
/// (bindings of back_project.wgsl and map_from_depth.wgsl).
pub struct DepthBatch {
    /// `Camera` uniform (intrinsics, frame count).
    pub camera: wgpu::Buffer,
    /// `world_from_camera` per frame.
    pub poses: wgpu::Buffer,
    /// Depth in metres, frame-major, row-major.
    pub depth: wgpu::Buffer,
    /// `BackProjectParams` uniform.
    pub params: wgpu::Buffer,
    /// Room for one ray end (`vec4`) per pixel.
    pub ends: wgpu::Buffer,
    /// Pixels in the batch.
    pub len: usize,
    pub width: u32,
    pub height: u32,
}
