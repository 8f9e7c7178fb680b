//! Writes a scene mesh as binary PLY (Z up, metres).

use std::path::Path;

use super::mesh::TriangleMesh;
use crate::error::Result;
use crate::export::write_atomic;

/// PLY bytes for a triangle mesh (world frame, +Z up).
pub fn mesh_ply_bytes(mesh: &TriangleMesh) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by scage (metres, +Z up)\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    let mut bytes = header.into_bytes();
    for p in &mesh.positions {
        for c in p.to_array() {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        bytes.push(3);
        for i in t {
            bytes.extend_from_slice(&i.to_le_bytes());
        }
    }
    bytes
}

/// Writes a triangle mesh as binary PLY (+Z up; load it back with the default `--up z`).
pub fn write_mesh_ply(path: &Path, mesh: &TriangleMesh) -> Result<()> {
    write_atomic(path, &mesh_ply_bytes(mesh))
}
