//! Mesh loaders: real files, round trips through our writers, and malformed
//! input (each must be a clear error naming the file and the problem).

mod common;

use std::path::Path;

use glam::Vec3;
use scage::scene::Scene;
use scage::scene::load::{LoadOptions, MeshFormat, UpAxis, load_mesh, load_mesh_bytes};
use scage::scene::mesh::TriangleMesh;
use scage::scene::{write_glb::mesh_glb_bytes, write_ply::mesh_ply_bytes};

fn cube(size: f32) -> TriangleMesh {
    let mut mesh = TriangleMesh::default();
    scage::scene::solid::Solid::aabb(Vec3::ZERO, Vec3::splat(size)).mesh_into(&mut mesh);
    mesh
}

fn load(bytes: &[u8], format: MeshFormat, options: &LoadOptions) -> scage::Result<TriangleMesh> {
    load_mesh_bytes(bytes, format, Path::new("test-input"), None, options).map(|(m, _)| m)
}

fn err(bytes: &[u8], format: MeshFormat) -> String {
    let e = load(bytes, format, &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("test-input: "),
        "error does not name the file: {e}"
    );
    e
}

#[test]
fn ply_and_glb_round_trip_through_our_writers() {
    let mesh = cube(2.0);
    let ply = load(
        &mesh_ply_bytes(&mesh),
        MeshFormat::Ply,
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(ply, mesh);
    // GLB is written +Y up and loaded back with glTF's default up axis.
    let glb = load(
        &mesh_glb_bytes(&mesh),
        MeshFormat::Gltf,
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(glb.triangles, mesh.triangles);
    for (a, b) in glb.positions.iter().zip(&mesh.positions) {
        assert!((*a - *b).length() < 1e-6, "{a} vs {b}");
    }
}

#[test]
fn ascii_ply_with_quads_and_extra_properties_loads() {
    let text = "ply\nformat ascii 1.0\ncomment a unit quad\nelement vertex 4\nproperty float x\nproperty float y\n\
                property float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\n\
                property uchar flags\nend_header\n0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n4 0 1 2 3 7\n";
    let m = load(text.as_bytes(), MeshFormat::Ply, &LoadOptions::default()).unwrap();
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn up_axis_and_scale_options_apply() {
    let mesh = cube(2000.0); // millimetres
    let bytes = mesh_ply_bytes(&mesh);
    let opts = LoadOptions {
        up: Some(UpAxis::Y),
        scale: 0.001,
    };
    let m = load(&bytes, MeshFormat::Ply, &opts).unwrap();
    let b = m.bounds();
    // File +Y becomes world +Z, file +Z becomes world -Y.
    assert!(
        (b.max.z - 2.0).abs() < 1e-6 && (b.min.y + 2.0).abs() < 1e-6,
        "{b:?}"
    );
    // Without --scale the extent check names the fix.
    let e = err(&bytes, MeshFormat::Ply);
    assert!(
        e.contains("larger than") && e.contains("--scale 0.001"),
        "{e}"
    );
}

#[test]
fn obj_loads_and_bad_obj_is_an_error() {
    let obj = "o quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    let m = load(obj.as_bytes(), MeshFormat::Obj, &LoadOptions::default()).unwrap();
    assert_eq!(m.triangles.len(), 2);
    let e = err(b"v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n", MeshFormat::Obj);
    assert!(e.contains("OBJ"), "{e}");
}

#[test]
fn malformed_ply_files_are_clear_errors() {
    let good = mesh_ply_bytes(&cube(1.0));
    assert!(err(b"plx\nformat ascii 1.0\n", MeshFormat::Ply).contains("magic"));
    let truncated = &good[..good.len() - 20];
    let e = err(truncated, MeshFormat::Ply);
    assert!(e.contains("PLY"), "{e}");
    let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\n\
                property float y\nproperty float z\nend_header\n";
    assert!(err(huge.as_bytes(), MeshFormat::Ply).contains("truncated"));
    let no_faces = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                    property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
    assert!(err(no_faces.as_bytes(), MeshFormat::Ply).contains("no triangles"));
    let bad_index = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                     property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
                     0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n";
    assert!(err(bad_index.as_bytes(), MeshFormat::Ply).contains("references vertex 7"));
    let nan = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
               property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
               0 0 nan\n1 0 0\n0 1 0\n3 0 1 2\n";
    let e = err(nan.as_bytes(), MeshFormat::Ply);
    assert!(e.contains("non-finite"), "{e}");
    assert_eq!(e.lines().count(), 1, "one line, not a parser dump: {e}");
    let inf = nan.replace("0 0 nan", "-inf 0 0");
    let e = err(inf.as_bytes(), MeshFormat::Ply);
    assert!(e.contains("non-finite") && e.lines().count() == 1, "{e}");
    let garbage = nan.replace("0 0 nan", "0 0 zero");
    let e = err(garbage.as_bytes(), MeshFormat::Ply);
    assert!(e.contains("zero") && !e.contains("non-finite"), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
    let degenerate = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                      property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\
                      0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n";
    assert!(err(degenerate.as_bytes(), MeshFormat::Ply).contains("zero area"));
}

/// A GLB whose JSON is `json` and whose binary chunk is `bin`.
fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut j = serde_json::to_vec(json).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend((b.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&b);
    out
}

/// The JSON of our writer's GLB for `mesh`, for editing.
fn glb_parts(mesh: &TriangleMesh) -> (serde_json::Value, Vec<u8>) {
    let bytes = mesh_glb_bytes(mesh);
    let jlen = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let json: serde_json::Value = serde_json::from_slice(&bytes[20..20 + jlen]).unwrap();
    let bin = bytes[20 + jlen + 8..].to_vec();
    (json, bin)
}

#[test]
fn gltf_required_extensions_texture_only_ok_compression_is_a_clear_error() {
    let (mut json, bin) = glb_parts(&cube(1.0));
    json["extensionsRequired"] =
        serde_json::json!(["KHR_texture_basisu", "KHR_materials_emissive_strength"]);
    json["extensionsUsed"] = json["extensionsRequired"].clone();
    load(&glb(&json, &bin), MeshFormat::Gltf, &LoadOptions::default()).unwrap();
    for ext in ["KHR_draco_mesh_compression", "EXT_meshopt_compression"] {
        json["extensionsRequired"] = serde_json::json!([ext]);
        json["extensionsUsed"] = serde_json::json!([ext]);
        let e = err(&glb(&json, &bin), MeshFormat::Gltf);
        assert!(e.contains(ext) && e.contains("not supported"), "{e}");
    }
}

#[test]
fn gltf_quantized_positions_and_node_transforms_are_applied() {
    // One triangle with normalized i16 positions, scaled ×2 and translated by a node matrix.
    let mut bin = Vec::new();
    for v in [[0i16, 0, 0], [32767, 0, 0], [0, 32767, 0]] {
        for c in v {
            bin.extend(c.to_le_bytes());
        }
    }
    bin.extend([0u8, 0]); // pad to 4
    let idx_offset = bin.len();
    for i in [0u16, 1, 2] {
        bin.extend(i.to_le_bytes());
    }
    let json = serde_json::json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_mesh_quantization"],
        "extensionsRequired": ["KHR_mesh_quantization"],
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "scale": [2.0, 2.0, 2.0], "translation": [1.0, 0.0, 0.0]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 18},
            {"buffer": 0, "byteOffset": idx_offset, "byteLength": 6}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [32767, 32767, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}
        ]
    });
    let opts = LoadOptions {
        up: Some(UpAxis::Z),
        scale: 1.0,
    };
    let m = load(&glb(&json, &bin), MeshFormat::Gltf, &opts).unwrap();
    assert!(
        (m.positions[1] - Vec3::new(3.0, 0.0, 0.0)).length() < 1e-4,
        "{:?}",
        m.positions
    );
    assert!((m.positions[2] - Vec3::new(1.0, 2.0, 0.0)).length() < 1e-4);
}

#[test]
fn malformed_gltf_files_are_clear_errors() {
    assert!(err(b"not a gltf", MeshFormat::Gltf).contains("not a glTF"));
    let good = mesh_glb_bytes(&cube(1.0));
    let e = err(&good[..good.len() / 2], MeshFormat::Gltf);
    assert!(e.contains("glTF"), "{e}");
    let (mut json, bin) = glb_parts(&cube(1.0));
    json["bufferViews"][0]["byteLength"] = serde_json::json!(1_000_000);
    let e = err(&glb(&json, &bin), MeshFormat::Gltf);
    assert!(e.contains("buffer"), "{e}");
    let (mut json, bin) = glb_parts(&cube(1.0));
    json["accessors"][1]["count"] = serde_json::json!(3000);
    let e = err(&glb(&json, &bin), MeshFormat::Gltf);
    assert!(e.contains("do not fit"), "{e}");
    let (mut json, mut bin) = glb_parts(&cube(1.0));
    bin[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
    json["accessors"][0].as_object_mut().unwrap().remove("min");
    let e = err(&glb(&json, &bin), MeshFormat::Gltf);
    assert!(e.contains("not finite") || e.contains("invalid"), "{e}");
}

#[test]
fn unknown_extension_and_missing_file_are_clear_errors() {
    let e = Scene::load("scene.fbx", &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("scene.fbx") && e.contains("unsupported mesh format"),
        "{e}"
    );
    let e = load_mesh(Path::new("/no/such/file.ply"), &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("/no/such/file.ply"), "{e}");
    let e = Scene::load("proc:nope", &LoadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown procedural scene"), "{e}");
}

#[test]
fn real_meshes_load_with_expected_sizes() {
    if let Some(p) = common::shared_real("van_gogh_room/van-gogh-room.mesh.ply") {
        let (m, stats) = load_mesh(&p, &LoadOptions::default()).unwrap();
        assert_eq!(m.positions.len(), 12064);
        assert_eq!(stats.triangles + stats.degenerate_removed, 11272);
        let e = stats.bounds.extent();
        assert!(
            (e.x - 6.77).abs() < 0.02 && (e.y - 3.54).abs() < 0.02 && (e.z - 3.86).abs() < 0.02,
            "{e:?}"
        );
    }
    if let Some(p) = common::shared_real("space_ship_hallway/space_ship_hallway.glb") {
        let (_, stats) = load_mesh(&p, &LoadOptions::default()).unwrap();
        assert_eq!(stats.triangles + stats.degenerate_removed, 53400);
    }
    if let Some(p) = common::shared_real("redwood_apartment_fragment/frag_115.ply") {
        let (m, stats) = load_mesh(&p, &LoadOptions::default()).unwrap();
        assert_eq!(m.positions.len(), 64365);
        assert_eq!(stats.triangles + stats.degenerate_removed, 127229);
    }
}

#[test]
fn gltf_with_external_bin_resolves_relative_to_the_file() {
    let dir = common::tempdir();
    let (mut json, bin) = glb_parts(&cube(1.0));
    json["buffers"][0]["uri"] = serde_json::json!("cube.bin");
    std::fs::write(dir.path().join("cube.bin"), &bin).unwrap();
    let path = dir.path().join("cube.gltf");
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let (m, _) = load_mesh(&path, &LoadOptions::default()).unwrap();
    assert_eq!(m.triangles.len(), 12);
    // From bytes, with no folder to resolve against, it is an error rather than a file read.
    let e = err(&serde_json::to_vec(&json).unwrap(), MeshFormat::Gltf);
    assert!(e.contains("buffers"), "{e}");
    // Absolute paths and other schemes are refused; a bad percent-escape is an error.
    for uri in [
        "/etc/passwd",
        "file:///etc/passwd",
        "https://example.com/b.bin",
        "%FF%FE.bin",
    ] {
        json["buffers"][0]["uri"] = serde_json::json!(uri);
        std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
        let e = load_mesh(&path, &LoadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("glTF buffer 0"), "{uri}: {e}");
    }
}

/// Inputs that once crashed a loader (found by `cargo fuzz`): each must now be
/// a clean error or a mesh, never a panic.
#[test]
fn fuzz_regressions_do_not_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let mut n = 0;
    for (dir, format) in [
        ("fuzz_gltf", MeshFormat::Gltf),
        ("fuzz_obj", MeshFormat::Obj),
        ("fuzz_ply", MeshFormat::Ply),
    ] {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        for e in entries {
            let bytes = std::fs::read(e.unwrap().path()).unwrap();
            let _ = load(&bytes, format, &LoadOptions::default());
            n += 1;
        }
    }
    assert!(n >= 2, "regression inputs missing");
}
