//! scene → depth on the CPU: the reference twin of `shaders/depth_render.wgsl`
//! (same camera model, same BVH traversal, same output convention).

use glam::Mat4;
use rayon::prelude::*;

use crate::error::Result;
use crate::scene::bvh::FlatBvh;
use crate::sensor::camera::{Intrinsics, validate_world_from_camera};
use crate::sensor::depth::DepthImage;

/// Renders one depth image per pose; rows are spread over the rayon pool.
pub fn render_depth_cpu(
    bvh: &FlatBvh,
    intrinsics: &Intrinsics,
    world_from_camera: &[Mat4],
) -> Result<Vec<DepthImage>> {
    intrinsics.validate()?;
    world_from_camera
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            validate_world_from_camera(pose, &format!("pose {i}"))?;
            let origin = pose.w_axis.truncate();
            let w = intrinsics.width as usize;
            let mut depth_m = vec![0.0f32; intrinsics.pixel_count()];
            depth_m.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
                for (u, out) in row.iter_mut().enumerate() {
                    let dir = pose.transform_vector3(intrinsics.ray_dir_camera(u as u32, v as u32));
                    *out = bvh
                        .cast_ray(origin, dir, intrinsics.max_depth_m)
                        .map_or(0.0, |h| h.t);
                }
            });
            Ok(DepthImage {
                depth_m,
                intrinsics: *intrinsics,
                world_from_camera: *pose,
            })
        })
        .collect()
}
