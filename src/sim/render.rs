//! scene → depth on the GPU (`shaders/depth_render.wgsl`).
//! CPU twin: [`super::render_cpu::render_depth_cpu`], same inputs and outputs.

use glam::Mat4;

use crate::error::{Error, Result};
use crate::gpu::kernel::{self, Kernel};
use crate::gpu::{GpuContext, shaders};
use crate::scene::bvh::FlatBvh;
use crate::sensor::camera::{Intrinsics, validate_world_from_camera};
use crate::sensor::depth::DepthImage;

/// Uploads a scene's BVH once and renders batches of poses.
pub struct DepthRenderer {
    /// Most poses rendered by one dispatch (also bounded by the device's binding size).
    pub max_poses_per_dispatch: usize,
    kernel: Kernel,
    nodes: wgpu::Buffer,
    triangles: wgpu::Buffer,
}

impl DepthRenderer {
    pub fn new(ctx: &GpuContext, bvh: &FlatBvh) -> Result<Self> {
        let kernel = Kernel::new(ctx, &shaders::RENDER_DEPTH)?;
        Ok(Self {
            max_poses_per_dispatch: 64,
            kernel,
            nodes: kernel::storage_from(ctx, "bvh nodes", &bvh.nodes)?,
            triangles: kernel::storage_from(ctx, "bvh triangles", &bvh.triangles)?,
        })
    }

    /// Renders one depth image per `world_from_camera` pose, batching as many
    /// poses per dispatch as the device's binding size allows.
    pub fn render(
        &self,
        ctx: &GpuContext,
        intrinsics: &Intrinsics,
        world_from_camera: &[Mat4],
    ) -> Result<Vec<DepthImage>> {
        intrinsics.validate()?;
        for (i, m) in world_from_camera.iter().enumerate() {
            validate_world_from_camera(m, &format!("pose {i}"))?;
        }
        let frame_bytes = intrinsics.pixel_count() as u64 * 4;
        let per_batch = ((ctx.max_storage_binding() / frame_bytes) as usize)
            .clamp(1, self.max_poses_per_dispatch.max(1));
        let mut out = Vec::with_capacity(world_from_camera.len());
        for batch in world_from_camera.chunks(per_batch) {
            let depth = self.render_batch(ctx, intrinsics, batch)?;
            for (pose, frame) in batch
                .iter()
                .zip(depth.chunks_exact(intrinsics.pixel_count()))
            {
                out.push(DepthImage {
                    depth_m: frame.to_vec(),
                    intrinsics: *intrinsics,
                    world_from_camera: *pose,
                });
            }
        }
        Ok(out)
    }

    /// One dispatch: returns depth for all poses, [pose][v][u].
    pub fn render_batch(
        &self,
        ctx: &GpuContext,
        intrinsics: &Intrinsics,
        world_from_camera: &[Mat4],
    ) -> Result<Vec<f32>> {
        if world_from_camera.is_empty() {
            return Ok(Vec::new());
        }
        let n = world_from_camera.len();
        let camera = kernel::uniform_from(ctx, "camera", &intrinsics.to_gpu(n as u32));
        let poses: Vec<[f32; 16]> = world_from_camera
            .iter()
            .map(|m| m.to_cols_array())
            .collect();
        let poses = kernel::storage_from(ctx, "poses", &poses)?;
        let len = intrinsics.pixel_count() * n;
        let depth = kernel::storage_zeroed(ctx, "depth", len as u64 * 4)?;
        let mut enc = kernel::encoder(ctx, "render_depth");
        self.kernel.record(
            ctx,
            &mut enc,
            &[&camera, &poses, &self.nodes, &self.triangles, &depth],
            [
                // 8x8 invocations of 2x2 pixels each (depth_render.wgsl)
                kernel::groups(intrinsics.width, 16),
                kernel::groups(intrinsics.height, 16),
                u32::try_from(n).map_err(|_| Error::invalid("poses", "too many poses"))?,
            ],
        );
        kernel::submit_and_read(ctx, enc, &depth, len)
    }
}
