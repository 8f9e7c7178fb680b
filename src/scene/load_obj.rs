//! Wavefront OBJ → triangle mesh, via `tobj`. Materials are ignored; polygons
//! are triangulated; all objects/groups are merged into one mesh.

use std::io::Cursor;
use std::path::Path;

use glam::Vec3;

use super::mesh::TriangleMesh;
use crate::error::{Error, Result};

/// Keeps only what a triangle mesh needs: `v`, `f`, `o` and `g` lines, with
/// face corners reduced to their position index. tobj 4.0 panics on some
/// malformed normal/texcoord references (found by fuzzing), which we never use.
fn positions_and_faces_only(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    for line in bytes.split(|&b| b == b'\n') {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let mut tokens = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|t| !t.is_empty());
        match tokens.next() {
            Some(b"v") | Some(b"o") | Some(b"g") => out.extend_from_slice(line),
            Some(b"f") => {
                out.push(b'f');
                for t in tokens {
                    out.push(b' ');
                    out.extend_from_slice(t.split(|&b| b == b'/').next().unwrap_or(t));
                }
            }
            _ => {}
        }
        out.push(b'\n');
    }
    out
}

/// Parses an OBJ file's bytes (file frame, file units).
pub fn parse(bytes: &[u8], origin: &Path) -> Result<TriangleMesh> {
    let bytes = positions_and_faces_only(bytes);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let (models, _materials) = tobj::load_obj_buf(&mut Cursor::new(&bytes), &options, |_| {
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
