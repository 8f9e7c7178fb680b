//! PLY (ASCII, binary little/big endian) → triangle mesh, via `ply-rs-bw`.
//!
//! Reads `vertex` {x, y, z} and `face` {vertex_indices | vertex_index};
//! polygons are fan-triangulated; every other element and property is ignored.

use std::io::Cursor;
use std::path::Path;

use glam::Vec3;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    ElementDef, Encoding, Property, PropertyAccess, PropertyAccessResult, PropertyType,
};

use super::mesh::TriangleMesh;
use crate::error::{Error, Result};

#[derive(Default)]
struct Vertex {
    p: [f64; 3],
}

impl Vertex {
    fn set(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        let i = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.p[i] = v;
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Self::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let v = match property {
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return PropertyAccessResult::Ignored,
        };
        self.set(name, v)
    }
}

#[derive(Default)]
struct Face {
    indices: Vec<i64>,
}

impl Face {
    fn is_index_list(name: &str) -> bool {
        name == "vertex_indices" || name == "vertex_index"
    }
}

impl PropertyAccess for Face {
    fn new() -> Self {
        Self::default()
    }
    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if !Self::is_index_list(name) {
            return PropertyAccessResult::Ignored;
        }
        self.indices = match property {
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

/// Ignores every property of elements we do not use.
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

/// Smallest number of payload bytes one element of `def` can occupy.
fn min_element_bytes(def: &ElementDef, encoding: Encoding) -> u64 {
    def.properties
        .values()
        .map(|p| match (&p.data_type, encoding) {
            // ASCII: at least one digit and a separator per value.
            (_, Encoding::Ascii) => 2,
            (PropertyType::Scalar(s), _) => scalar_bytes(s),
            (PropertyType::List(count, _), _) => scalar_bytes(count),
        })
        .sum::<u64>()
        .max(1)
}

fn scalar_bytes(s: &ply_rs_bw::ply::ScalarType) -> u64 {
    use ply_rs_bw::ply::ScalarType::*;
    match s {
        Char | UChar => 1,
        Short | UShort => 2,
        Int | UInt | Float => 4,
        Double => 8,
    }
}

/// The PLY parser's multi-line message (its grammar dump) as one line: the
/// first line and the offending text, naming non-finite numbers.
fn one_line(message: &str) -> String {
    let head = message
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("unreadable data")
        .trim_end_matches('.');
    let offending = message
        .lines()
        .find_map(|l| l.trim().strip_prefix("String:"))
        .map(|l| l.trim().trim_matches('\''));
    let Some(text) = offending else {
        return head.to_string();
    };
    let shown: String = text.chars().take(80).collect();
    let non_finite = text.split_whitespace().any(|w| {
        let w = w.trim_start_matches(['+', '-']).to_ascii_lowercase();
        w == "nan" || w.starts_with("inf")
    });
    if non_finite {
        format!("{head} {shown:?}: non-finite numbers (nan, inf) are not valid coordinates")
    } else {
        format!("{head} {shown:?}")
    }
}

/// Parses a PLY file's bytes (file frame, file units).
pub fn parse(bytes: &[u8], origin: &Path) -> Result<TriangleMesh> {
    if !bytes.starts_with(b"ply") {
        return Err(Error::mesh(
            origin,
            "not a PLY file: it does not start with the 'ply' magic line",
        ));
    }
    let fail = |what: &str, e: &dyn std::fmt::Display| {
        Error::mesh(origin, format!("{what}: {}", one_line(&e.to_string())))
    };
    let mut reader = Reader::new(Cursor::new(bytes));
    let header = Parser::<Skip>::new()
        .read_header(&mut reader)
        .map_err(|e| fail("malformed PLY header", &e))?;

    // Reject headers that promise more elements than the file could hold, before allocating.
    let payload_bytes = bytes.len() as u64;
    for def in header.elements.values() {
        let need = (def.count as u64).saturating_mul(min_element_bytes(def, header.encoding));
        if need > payload_bytes {
            return Err(Error::mesh(
                origin,
                format!(
                    "truncated PLY: header declares {} '{}' elements (≥ {need} bytes) but the file has {payload_bytes} bytes",
                    def.count, def.name
                ),
            ));
        }
    }
    let vertex_def = header
        .elements
        .get("vertex")
        .ok_or_else(|| Error::mesh(origin, "PLY has no 'vertex' element"))?;
    for axis in ["x", "y", "z"] {
        if !vertex_def.properties.contains_key(axis) {
            return Err(Error::mesh(
                origin,
                format!("PLY 'vertex' element has no '{axis}' property"),
            ));
        }
    }

    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for def in header.elements.values() {
        match def.name.as_str() {
            "vertex" => {
                vertices = Parser::<Vertex>::new()
                    .read_payload_for_element(&mut reader, def, &header)
                    .map_err(|e| fail("reading PLY vertices", &e))?;
            }
            "face" => {
                if !def.properties.keys().any(|k| Face::is_index_list(k)) {
                    return Err(Error::mesh(
                        origin,
                        "PLY 'face' element has no 'vertex_indices' list",
                    ));
                }
                faces = Parser::<Face>::new()
                    .read_payload_for_element(&mut reader, def, &header)
                    .map_err(|e| fail("reading PLY faces", &e))?;
            }
            _ => {
                Parser::<Skip>::new()
                    .read_payload_for_element(&mut reader, def, &header)
                    .map_err(|e| fail(&format!("reading PLY element '{}'", def.name), &e))?;
            }
        }
    }

    let positions: Vec<Vec3> = vertices
        .iter()
        .map(|v| Vec3::new(v.p[0] as f32, v.p[1] as f32, v.p[2] as f32))
        .collect();
    let n = positions.len() as i64;
    let mut triangles = Vec::with_capacity(faces.len());
    for (fi, f) in faces.iter().enumerate() {
        if let Some(&bad) = f.indices.iter().find(|&&i| i < 0 || i >= n) {
            return Err(Error::mesh(
                origin,
                format!("face {fi} references vertex {bad} but the file has {n} vertices"),
            ));
        }
        for k in 2..f.indices.len() {
            triangles.push([
                f.indices[0] as u32,
                f.indices[k - 1] as u32,
                f.indices[k] as u32,
            ]);
        }
    }
    Ok(TriangleMesh::new(positions, triangles))
}
