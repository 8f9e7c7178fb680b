//! Wavefront OBJ → triangle mesh, via `tobj`. Materials are ignored; polygons
//! are triangulated; all objects/groups are merged into one mesh.

use std::io::Cursor;
use std::path::Path;

use glam::Vec3;

use super::mesh::TriangleMesh;
use crate::error::{Error, Result};

/// Parses an OBJ file's bytes (file frame, file units).
pub fn parse(bytes: &[u8], origin: &Path) -> Result<TriangleMesh> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let (models, _materials) = tobj::load_obj_buf(&mut Cursor::new(bytes), &options, |_| {
        // Materials only carry appearance; skip the .mtl file entirely.
        Ok(Default::default())
    })
    .map_err(|e| Error::mesh(origin, format!("malformed OBJ: {e}")))?;

    let mut mesh = TriangleMesh::default();
    for model in &models {
        let m = &model.mesh;
        if m.positions.len() % 3 != 0 {
            return Err(Error::mesh(
                origin,
                "malformed OBJ: vertex with fewer than 3 coordinates",
            ));
        }
        let part = TriangleMesh::new(
            m.positions
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2]))
                .collect(),
            m.indices
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect(),
        );
        let n = part.positions.len();
        if let Some(t) = part
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::mesh(
                origin,
                format!(
                    "OBJ object '{}' has a face referencing vertex {} of {n}",
                    model.name,
                    t.iter().max().unwrap() + 1
                ),
            ));
        }
        mesh.append(&part);
    }
    Ok(mesh)
}
