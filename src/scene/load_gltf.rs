//! glTF 2.0 (`.glb`, `.gltf`) → triangle mesh, via the `gltf` crate.
//!
//! Node transforms are applied (file frame, file units). Textures and
//! materials are ignored, so files whose *required* extensions only concern
//! appearance (e.g. HM3D's `KHR_texture_basisu`) load fine. Quantized
//! geometry (`KHR_mesh_quantization`) is read. Draco and meshopt compression
//! are reported as a clear error: no well-kept pure-Rust decoder exists for
//! Draco, so decompress such files first (e.g. `gltf-transform copy in.glb out.glb`).

use std::path::Path;

use glam::{Mat4, Vec3};

use super::mesh::TriangleMesh;
use crate::error::{Error, Result};

/// Required extensions that only affect appearance and are safe to ignore.
const IGNORABLE_EXTENSIONS: &[&str] = &[
    "KHR_texture_basisu",
    "KHR_texture_transform",
    "EXT_texture_webp",
    "EXT_texture_avif",
    "MSFT_texture_dds",
    "KHR_lights_punctual",
    "KHR_materials_variants",
    "EXT_lights_image_based",
];

/// Required extensions that change geometry in ways we decode ourselves.
const HANDLED_GEOMETRY_EXTENSIONS: &[&str] = &["KHR_mesh_quantization"];

/// Node nesting deeper than this is treated as malformed (guards against cycles).
const MAX_NODE_DEPTH: usize = 128;

/// Parses a glTF/GLB file's bytes. `base_dir` resolves external `.bin` files.
pub fn parse(bytes: &[u8], origin: &Path, base_dir: Option<&Path>) -> Result<TriangleMesh> {
    let fail = |what: &str, e: &dyn std::fmt::Display| Error::mesh(origin, format!("{what}: {e}"));
    let is_glb = bytes.starts_with(b"glTF");
    if !is_glb && !bytes.trim_ascii_start().starts_with(b"{") {
        return Err(Error::mesh(
            origin,
            "not a glTF file: expected the binary 'glTF' magic or a JSON object",
        ));
    }
    if is_glb {
        // gltf 1.4 subtracts the 12-byte header from the declared length unchecked
        // (an overflow panic found by fuzzing): check the header first.
        let declared = bytes
            .get(8..12)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if !declared.is_some_and(|len| len >= 12 && len as usize <= bytes.len()) {
            return Err(Error::mesh(
                origin,
                format!(
                    "malformed glTF binary (GLB): header declares {declared:?} bytes, the file has {}",
                    bytes.len()
                ),
            ));
        }
    }
    let gltf =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| fail("malformed glTF", &e))?;
    let blob = gltf.blob;
    let mut root = gltf.document.into_json();

    for ext in &root.extensions_required {
        let e = ext.as_str();
        if e.starts_with("KHR_materials_") || IGNORABLE_EXTENSIONS.contains(&e) {
            continue;
        }
        if HANDLED_GEOMETRY_EXTENSIONS.contains(&e) {
            continue;
        }
        let why = match e {
            "KHR_draco_mesh_compression" => {
                "Draco-compressed geometry is not supported (no well-kept Rust decoder); \
                 decompress it first, e.g. `npx @gltf-transform/cli copy in.glb out.glb`"
            }
            "EXT_meshopt_compression" | "KHR_meshopt_compression" => {
                "meshopt-compressed geometry is not supported; decompress it first, \
                 e.g. `npx @gltf-transform/cli copy in.glb out.glb`"
            }
            "EXT_mesh_gpu_instancing" => "GPU-instanced meshes are not supported",
            _ => "this required extension is not supported",
        };
        return Err(Error::mesh(
            origin,
            format!("glTF requires extension {e}: {why}"),
        ));
    }
    // Our own checks above replace the crate's required-extension check.
    root.extensions_required.clear();
    // gltf-json's validation indexes POSITION accessors before checking them (a
    // panic on hostile files, found by fuzzing): check those indices first.
    for (mi, m) in root.meshes.iter().enumerate() {
        for (pi, p) in m.primitives.iter().enumerate() {
            for (semantic, index) in &p.attributes {
                if index.value() >= root.accessors.len() {
                    return Err(Error::mesh(
                        origin,
                        format!(
                            "invalid glTF: mesh {mi} primitive {pi} attribute {semantic:?} names accessor {} of {}",
                            index.value(),
                            root.accessors.len()
                        ),
                    ));
                }
            }
        }
    }
    let document = gltf::Document::from_json(root).map_err(|e| fail("invalid glTF", &e))?;
    let buffers = read_buffers(&document, base_dir, blob, origin)?;

    let mut mesh = TriangleMesh::default();
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next());
    match scene {
        Some(scene) => {
            for node in scene.nodes() {
                add_node(&node, Mat4::IDENTITY, &buffers, &mut mesh, origin, 0)?;
            }
        }
        None => {
            // No scene: take every mesh once, untransformed.
            for m in document.meshes() {
                add_mesh(&m, Mat4::IDENTITY, &buffers, &mut mesh, origin)?;
            }
        }
    }
    Ok(mesh)
}

fn add_node(
    node: &gltf::Node,
    parent: Mat4,
    buffers: &[Vec<u8>],
    out: &mut TriangleMesh,
    origin: &Path,
    depth: usize,
) -> Result<()> {
    if depth > MAX_NODE_DEPTH {
        return Err(Error::mesh(
            origin,
            format!("glTF node hierarchy deeper than {MAX_NODE_DEPTH} (cyclic?)"),
        ));
    }
    let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
    if let Some(m) = node.mesh() {
        add_mesh(&m, world, buffers, out, origin)?;
    }
    for child in node.children() {
        add_node(&child, world, buffers, out, origin, depth + 1)?;
    }
    Ok(())
}

fn add_mesh(
    m: &gltf::Mesh,
    world: Mat4,
    buffers: &[Vec<u8>],
    out: &mut TriangleMesh,
    origin: &Path,
) -> Result<()> {
    use gltf::mesh::Mode;
    for (pi, prim) in m.primitives().enumerate() {
        let what = format!("mesh {} primitive {pi}", m.index());
        let mode = prim.mode();
        if !matches!(
            mode,
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
        ) {
            continue; // points and lines carry no surface
        }
        let Some(pos_acc) = prim.get(&gltf::Semantic::Positions) else {
            return Err(Error::mesh(
                origin,
                format!("{what} has no POSITION attribute"),
            ));
        };
        let pos = read_accessor(&pos_acc, buffers, origin, &what)?;
        if pos_acc.dimensions().multiplicity() != 3 {
            return Err(Error::mesh(
                origin,
                format!("{what}: POSITION is not a VEC3"),
            ));
        }
        let n = pos_acc.count();
        let idx: Vec<u32> = match prim.indices() {
            Some(acc) => {
                if acc.dimensions().multiplicity() != 1 {
                    return Err(Error::mesh(
                        origin,
                        format!("{what}: indices are not scalars"),
                    ));
                }
                read_accessor(&acc, buffers, origin, &what)?
                    .into_iter()
                    .map(|v| v as u32)
                    .collect()
            }
            None => (0..n as u32).collect(),
        };
        if let Some(&bad) = idx.iter().find(|&&i| i as usize >= n) {
            return Err(Error::mesh(
                origin,
                format!("{what}: index {bad} out of range for {n} vertices"),
            ));
        }
        let base = out.positions.len() as u32;
        out.positions.extend(
            pos.chunks_exact(3)
                .map(|c| world.transform_point3(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))),
        );
        let tri = |a: u32, b: u32, c: u32| [base + a, base + b, base + c];
        match mode {
            Mode::Triangles => out
                .triangles
                .extend(idx.chunks_exact(3).map(|c| tri(c[0], c[1], c[2]))),
            Mode::TriangleStrip => out.triangles.extend((2..idx.len()).map(|k| {
                if k % 2 == 0 {
                    tri(idx[k - 2], idx[k - 1], idx[k])
                } else {
                    tri(idx[k - 1], idx[k - 2], idx[k])
                }
            })),
            Mode::TriangleFan => out
                .triangles
                .extend((2..idx.len()).map(|k| tri(idx[0], idx[k - 1], idx[k]))),
            _ => unreachable!(),
        }
    }
    Ok(())
}

/// Reads an accessor as f64 components (exact for u32 indices) (normalized integers mapped to [-1, 1] / [0, 1]),
/// with every offset and length checked against the buffers.
fn read_accessor(
    acc: &gltf::Accessor,
    buffers: &[Vec<u8>],
    origin: &Path,
    what: &str,
) -> Result<Vec<f64>> {
    use gltf::accessor::DataType;
    let err = |p: String| Error::mesh(origin, format!("{what}: accessor {}: {p}", acc.index()));
    if acc.sparse().is_some() {
        return Err(err("sparse accessors are not supported".into()));
    }
    let dims = acc.dimensions().multiplicity();
    let count = acc.count();
    let comp = acc.data_type().size();
    let elem = dims * comp;
    let Some(view) = acc.view() else {
        // Per the spec an accessor without a view is all zeros.
        if count > 1 << 24 {
            return Err(err(format!("{count} elements without a buffer view")));
        }
        return Ok(vec![0.0; count * dims]);
    };
    let data: &[u8] = &buffers[view.buffer().index()];
    let stride = view.stride().unwrap_or(elem);
    let view_end = view.offset().checked_add(view.length());
    if view_end.is_none_or(|e| e > data.len()) {
        return Err(err(format!(
            "buffer view {} exceeds its buffer ({} bytes)",
            view.index(),
            data.len()
        )));
    }
    let view_bytes = &data[view.offset()..view.offset() + view.length()];
    if count > 0 {
        let need = (count as u128 - 1) * stride as u128 + acc.offset() as u128 + elem as u128;
        if stride < elem || need > view_bytes.len() as u128 {
            return Err(err(format!(
                "{count} elements of {elem} bytes (stride {stride}) do not fit in buffer view {} ({} bytes)",
                view.index(),
                view_bytes.len()
            )));
        }
    }
    let normalized = acc.normalized();
    let mut out = Vec::with_capacity(count * dims);
    for i in 0..count {
        let start = acc.offset() + i * stride;
        for c in 0..dims {
            let b = &view_bytes[start + c * comp..start + (c + 1) * comp];
            let v = match acc.data_type() {
                DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                DataType::U16 => {
                    let v = u16::from_le_bytes([b[0], b[1]]) as f64;
                    if normalized { v / 65535.0 } else { v }
                }
                DataType::I16 => {
                    let v = i16::from_le_bytes([b[0], b[1]]) as f64;
                    if normalized {
                        (v / 32767.0).max(-1.0)
                    } else {
                        v
                    }
                }
                DataType::U8 => {
                    let v = b[0] as f64;
                    if normalized { v / 255.0 } else { v }
                }
                DataType::I8 => {
                    let v = b[0] as i8 as f64;
                    if normalized { (v / 127.0).max(-1.0) } else { v }
                }
            };
            out.push(v);
        }
    }
    Ok(out)
}

/// The bytes of every buffer: the GLB binary chunk, a base64 `data:` URI, or
/// a file relative to the glTF file (`base_dir`). Other schemes and absolute
/// paths are refused. (Written here rather than using gltf's importer, whose
/// URI decoding panics on malformed input, found by fuzzing.)
fn read_buffers(
    document: &gltf::Document,
    base_dir: Option<&Path>,
    mut blob: Option<Vec<u8>>,
    origin: &Path,
) -> Result<Vec<Vec<u8>>> {
    use base64::Engine;
    let mut out = Vec::new();
    for buffer in document.buffers() {
        let what = format!("glTF buffer {}", buffer.index());
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                Error::mesh(
                    origin,
                    format!("{what} refers to a missing GLB binary chunk"),
                )
            })?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let Some((_, b64)) = rest.split_once(";base64,") else {
                        return Err(Error::mesh(
                            origin,
                            format!("{what}: data URI is not base64"),
                        ));
                    };
                    base64::engine::general_purpose::STANDARD
                        .decode(b64)
                        .map_err(|e| {
                            Error::mesh(origin, format!("{what}: bad base64 data URI: {e}"))
                        })?
                } else {
                    let rel = urlencoding::decode(uri).map_err(|e| {
                        Error::mesh(origin, format!("{what}: bad URI {uri:?}: {e}"))
                    })?;
                    let rel = Path::new(rel.as_ref());
                    if uri.contains(':') || rel.is_absolute() {
                        return Err(Error::mesh(
                            origin,
                            format!(
                                "{what}: URI {uri:?} must be a relative file path or a data URI"
                            ),
                        ));
                    }
                    let Some(dir) = base_dir else {
                        return Err(Error::mesh(
                            origin,
                            format!(
                                "{what} refers to an external file {uri:?}, but the glTF was given as bytes with no folder to resolve buffers against"
                            ),
                        ));
                    };
                    let path = dir.join(rel);
                    std::fs::read(&path).map_err(|e| Error::io(&path, e))?
                }
            }
        };
        if data.len() < buffer.length() {
            return Err(Error::mesh(
                origin,
                format!(
                    "{what} declares {} bytes but holds {}",
                    buffer.length(),
                    data.len()
                ),
            ));
        }
        out.push(data);
    }
    Ok(out)
}
