//! depth → points: back-projection of depth images into world-frame points,
//! on the GPU (`shaders/back_project.wgsl`) and its CPU twin.
//!
//! Output convention (both twins): one `[x, y, z, w]` per pixel, world frame,
//! metres; `w = 1` for a valid return and `w = 0` (all zeros) for none.
//! Invalid: depth 0, negative, NaN/inf or beyond `max_depth_m`. Real sensors
//! report missing returns as NaN or 0, so these are data, not errors.

use glam::{Vec3, Vec4};

use super::camera::validate_world_from_camera;
use super::depth::DepthImage;
use crate::error::{Error, Result};
use crate::gpu::kernel::{self, Access, Kernel};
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

/// True when `d` is a usable return for a sensor of range `max_depth_m`.
pub fn is_valid_depth(d: f32, max_depth_m: f32) -> bool {
    d.is_finite() && d > 0.0 && d <= max_depth_m
}

/// CPU twin of `back_project.wgsl`: all frames' pixels, frame-major.
pub fn back_project_cpu(frames: &[DepthImage]) -> Result<Vec<Vec4>> {
    check_frames(frames)?;
    let mut out = Vec::with_capacity(frames.iter().map(|f| f.depth_m.len()).sum());
    for f in frames {
        let k = &f.intrinsics;
        for v in 0..k.height {
            for u in 0..k.width {
                let d = f.depth_m[(v * k.width + u) as usize];
                out.push(if is_valid_depth(d, k.max_depth_m) {
                    let p_cam = k.ray_dir_camera(u, v) * d;
                    f.world_from_camera.transform_point3(p_cam).extend(1.0)
                } else {
                    Vec4::ZERO
                });
            }
        }
    }
    Ok(out)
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
            kernel: Kernel::new(
                ctx,
                &shaders::BACK_PROJECT,
                "back_project",
                &[
                    Access::Uniform,
                    Access::Read,
                    Access::Read,
                    Access::ReadWrite,
                ],
            )?,
        })
    }

    /// All frames' pixels, frame-major (same layout as [`back_project_cpu`]).
    pub fn run(&self, ctx: &GpuContext, frames: &[DepthImage]) -> Result<Vec<Vec4>> {
        check_frames(frames)?;
        let Some(first) = frames.first() else {
            return Ok(Vec::new());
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
        let points = kernel::storage_zeroed(ctx, "points", depth.len() as u64 * 16)?;
        let mut enc = kernel::encoder(ctx, "back_project");
        self.kernel.record(
            ctx,
            &mut enc,
            &[&camera, &poses, &depth_buf, &points],
            [
                kernel::groups(k.width, 8),
                kernel::groups(k.height, 8),
                n as u32,
            ],
        );
        let raw: Vec<[f32; 4]> = kernel::submit_and_read(ctx, enc, &points, depth.len())?;
        Ok(raw.into_iter().map(Vec4::from).collect())
    }
}
