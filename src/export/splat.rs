//! Offscreen images of coloured point clouds: points projected through a
//! pinhole camera with a z-buffer, each drawn as a square splat of the
//! point's world size (P̃ holds one point per voxel, so a splat of the
//! voxel's size makes a surface read as a surface, near or far). Background
//! black. Used for anomaly and feature views of P̃.

use std::path::Path;

use glam::{Mat4, Vec3};

use crate::error::Result;
use crate::sensor::camera::Intrinsics;

/// RGB image of `points` seen from `world_from_camera` (x right, y down, z forward).
pub fn splat_rgb(
    points: &[Vec3],
    colors: &[[u8; 3]],
    world_from_camera: &Mat4,
    k: &Intrinsics,
    point_size_m: f32,
) -> Vec<u8> {
    let (w, h) = (k.width as i32, k.height as i32);
    let camera_from_world = world_from_camera.inverse();
    let mut depth = vec![f32::INFINITY; (w * h) as usize];
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for (p, c) in points.iter().zip(colors) {
        let q = camera_from_world.transform_point3(*p);
        if q.z <= 0.05 || q.z > k.max_depth_m {
            continue;
        }
        let u = (k.fx * q.x / q.z + k.cx).floor() as i32;
        let v = (k.fy * q.y / q.z + k.cy).floor() as i32;
        // Half the projected size, a little more so neighbours overlap.
        let radius_px = splat_radius_px(point_size_m, k.fx, q.z);
        for dv in -radius_px..=radius_px {
            for du in -radius_px..=radius_px {
                let (x, y) = (u + du, v + dv);
                if x < 0 || y < 0 || x >= w || y >= h {
                    continue;
                }
                let i = (y * w + x) as usize;
                if q.z < depth[i] {
                    depth[i] = q.z;
                    rgb[3 * i..3 * i + 3].copy_from_slice(c);
                }
            }
        }
    }
    rgb
}

/// Pixel half-width of a splat of world size `size_m` at depth `z_m`
/// (focal length `fx_px`): 0.6 × the projected size, at most 24 pixels.
pub fn splat_radius_px(size_m: f32, fx_px: f32, z_m: f32) -> i32 {
    ((0.6 * size_m * fx_px / z_m.max(1e-3)).round() as i32).clamp(0, 24)
}

/// Writes [`splat_rgb`] as a PNG.
pub fn write_splat_png(
    path: &Path,
    points: &[Vec3],
    colors: &[[u8; 3]],
    world_from_camera: &Mat4,
    k: &Intrinsics,
    point_size_m: f32,
) -> Result<()> {
    let rgb = splat_rgb(points, colors, world_from_camera, k, point_size_m);
    super::write_rgb_png(path, k.width, k.height, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall of 5 cm points seen from 0.5 m and from 4 m: without holes
    /// between points at either distance.
    #[test]
    fn a_wall_of_points_reads_as_a_surface_near_and_far() {
        let k = Intrinsics::from_fov(120, 120, 60f32.to_radians(), 10.0);
        for dist in [0.5f32, 4.0] {
            let mut pts = Vec::new();
            for i in -60..=60 {
                for j in -60..=60 {
                    pts.push(Vec3::new(i as f32 * 0.05, j as f32 * 0.05, dist));
                }
            }
            let colors = vec![[255u8, 0, 0]; pts.len()];
            let rgb = splat_rgb(&pts, &colors, &Mat4::IDENTITY, &k, 0.05);
            let lit = rgb.chunks(3).filter(|p| p[0] == 255).count();
            assert_eq!(lit, 120 * 120, "holes at {dist} m");
        }
        assert_eq!(splat_radius_px(0.05, 100.0, 0.5), 6);
        assert_eq!(splat_radius_px(0.05, 100.0, 100.0), 0);
    }
}
