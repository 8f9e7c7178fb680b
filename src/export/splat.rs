//! Offscreen images of coloured point clouds: points projected through a
//! pinhole camera with a z-buffer, each drawn as a small square splat.
//! Background black. Used for anomaly and feature views of P̃.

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
    radius_px: i32,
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

/// Writes [`splat_rgb`] as a PNG.
pub fn write_splat_png(
    path: &Path,
    points: &[Vec3],
    colors: &[[u8; 3]],
    world_from_camera: &Mat4,
    k: &Intrinsics,
    radius_px: i32,
) -> Result<()> {
    let rgb = splat_rgb(points, colors, world_from_camera, k, radius_px);
    super::write_rgb_png(path, k.width, k.height, &rgb)
}
