//! Binary little-endian PLY writers for point clouds and triangle meshes.

use std::path::Path;

use glam::Vec3;

use super::write_atomic;
use crate::error::Result;

/// PLY bytes for points with optional per-point RGB colours.
pub fn points_ply_bytes(points: &[Vec3], colors: Option<&[[u8; 3]]>) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by scage\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n",
        points.len()
    );
    if colors.is_some() {
        out.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    out.push_str("end_header\n");
    let mut bytes = out.into_bytes();
    for (i, p) in points.iter().enumerate() {
        for c in p.to_array() {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
        if let Some(cols) = colors {
            bytes.extend_from_slice(&cols[i]);
        }
    }
    bytes
}

/// Writes a point cloud as binary PLY.
pub fn write_points_ply(path: &Path, points: &[Vec3], colors: Option<&[[u8; 3]]>) -> Result<()> {
    if let Some(c) = colors {
        assert_eq!(c.len(), points.len(), "one colour per point");
    }
    write_atomic(path, &points_ply_bytes(points, colors))
}
