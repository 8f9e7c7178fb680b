//! scene → depth on the CPU: the reference twin of `shaders/depth_render.wgsl`
//! (same camera model, same BVH traversal, same output convention).

use glam::Mat4;
use rayon::prelude::*;

use crate::error::Result;
use crate::scene::bvh::FlatBvh;
use crate::sensor::camera::{Intrinsics, validate_world_from_camera};
use crate::sensor::depth::DepthImage;

/// Renders one depth image per pose; pairs of rows are spread over the rayon
/// pool, and each 2×2 pixel block is traversed as one packet
/// ([`FlatBvh::cast_ray4`]), as the GPU kernel does: on a CPU that is about
/// twice as fast as one ray at a time, with the same depth per pixel.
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
            depth_m
                .par_chunks_mut(2 * w)
                .enumerate()
                .for_each(|(pair, rows)| {
                    let v0 = 2 * pair as u32;
                    let rows_here = (rows.len() / w) as u32;
                    for u0 in (0..intrinsics.width).step_by(2) {
                        // Pixels (u0, v0), (u0 + 1, v0), (u0, v0 + 1), (u0 + 1, v0 + 1).
                        let pixel = |k: u32| (u0 + (k & 1), v0 + (k >> 1));
                        let inside = |k: u32| {
                            let (u, v) = pixel(k);
                            u < intrinsics.width && v < v0 + rows_here
                        };
                        let dirs = std::array::from_fn(|k| {
                            let (u, v) = pixel(k as u32);
                            pose.transform_vector3(intrinsics.ray_dir_camera(u, v))
                        });
                        let t_max = std::array::from_fn(|k| {
                            if inside(k as u32) {
                                intrinsics.max_depth_m
                            } else {
                                -1.0
                            }
                        });
                        let hits = bvh.cast_ray4(origin, dirs, t_max);
                        for (k, hit) in hits.iter().enumerate() {
                            let k = k as u32;
                            if inside(k) {
                                let (u, v) = pixel(k);
                                rows[((v - v0) as usize) * w + u as usize] =
                                    hit.map_or(0.0, |h| h.t);
                            }
                        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::sensor::camera::Pose;

    /// The same frame one ray at a time ([`FlatBvh::cast_ray`]): the reference
    /// the packet renderer is tested against.
    fn render_depth_cpu_per_ray(
        bvh: &FlatBvh,
        intrinsics: &Intrinsics,
        pose: &Mat4,
    ) -> Result<DepthImage> {
        intrinsics.validate()?;
        validate_world_from_camera(pose, "pose")?;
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
    }

    /// Every pixel's depth from the packet renderer equals the per-ray one
    /// bit for bit, on a furnished apartment from poses inside it, looking
    /// level, up and down, and with an odd image size (partial packets).
    #[test]
    fn packets_render_the_same_depth_as_one_ray_at_a_time() {
        let scene = Scene::load("proc:tiny", &Default::default()).expect("the tiny scene");
        let bvh = FlatBvh::build(&scene.mesh).expect("bvh");
        let max_depth_m = Intrinsics::default().max_depth_m;
        let fov = 77.32_f32.to_radians();
        let even = Intrinsics::from_fov(160, 120, fov, max_depth_m);
        let odd = Intrinsics::from_fov(37, 23, fov, max_depth_m);
        let start = scene.start_poses[0];
        let mut compared = 0usize;
        let mut hits = 0usize;
        for (k, yaw) in [0.0f32, 1.3, 2.9, 4.4].into_iter().enumerate() {
            for pitch in [0.0f32, -0.5, 0.4] {
                let position = start.position + glam::Vec3::new(0.1 * k as f32, -0.07, 0.0);
                let pose = Pose::new(position, yaw, pitch).world_from_camera();
                for intr in [even, odd] {
                    let packets = render_depth_cpu(&bvh, &intr, &[pose]).expect("render");
                    let single = render_depth_cpu_per_ray(&bvh, &intr, &pose).expect("render");
                    for (i, (a, b)) in packets[0].depth_m.iter().zip(&single.depth_m).enumerate() {
                        assert_eq!(a.to_bits(), b.to_bits(), "pixel {i}: {a} vs {b}");
                        hits += (*b > 0.0) as usize;
                    }
                    compared += single.depth_m.len();
                }
            }
        }
        assert!(hits > compared / 2, "{hits} hits of {compared} pixels");
    }
}
