//! Mesh files → [`TriangleMesh`] in the world frame (metres, +Z up).
//!
//! Supported: glTF 2.0 (`.glb`, `.gltf`), PLY (ASCII and binary), Wavefront
//! OBJ. Every failure is an [`Error::Mesh`] naming the file and the problem.
//!
//! Up axis: glTF files are +Y up by specification; PLY and OBJ have no
//! convention and default to +Z up. `--up` overrides either.

use std::path::Path;

use glam::{Affine3A, Mat3, Vec3};

use super::mesh::{MeshStats, TriangleMesh};
use super::{load_gltf, load_obj, load_ply};
use crate::error::{Error, Result};

/// Largest mesh file read, in bytes (2 GiB); larger files are almost certainly not one indoor scene.
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Which axis of the file points up.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
pub enum UpAxis {
    #[value(name = "x")]
    #[serde(rename = "x")]
    X,
    #[value(name = "y")]
    #[serde(rename = "y")]
    Y,
    #[value(name = "z")]
    #[serde(rename = "z")]
    Z,
    #[value(name = "-x")]
    #[serde(rename = "-x")]
    NegX,
    #[value(name = "-y")]
    #[serde(rename = "-y")]
    NegY,
    #[value(name = "-z")]
    #[serde(rename = "-z")]
    NegZ,
}

impl UpAxis {
    /// The rotation (det +1) taking file coordinates to world coordinates (+Z up).
    pub fn world_from_file(self) -> Mat3 {
        // Columns are the images of the file's x, y, z axes.
        let (x, y, z) = match self {
            UpAxis::Z => (Vec3::X, Vec3::Y, Vec3::Z),
            UpAxis::Y => (Vec3::X, Vec3::Z, -Vec3::Y),
            UpAxis::X => (Vec3::Z, Vec3::X, Vec3::Y),
            UpAxis::NegZ => (Vec3::X, -Vec3::Y, -Vec3::Z),
            UpAxis::NegY => (Vec3::X, -Vec3::Z, Vec3::Y),
            UpAxis::NegX => (-Vec3::Z, Vec3::Y, Vec3::X),
        };
        Mat3::from_cols(x, y, z)
    }
}

/// The mesh files (.glb/.gltf/.ply/.obj) directly in `dir`, sorted (a
/// suite folder, a training `--meshes` folder).
pub fn mesh_files(dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| MeshFormat::from_path(p).is_ok())
        .collect();
    files.sort();
    Ok(files)
}

/// Mesh file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    Gltf,
    Ply,
    Obj,
}

impl MeshFormat {
    /// The format implied by a file extension.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("glb") | Some("gltf") => Ok(MeshFormat::Gltf),
            Some("ply") => Ok(MeshFormat::Ply),
            Some("obj") => Ok(MeshFormat::Obj),
            other => Err(Error::mesh(
                path,
                format!(
                    "unsupported mesh format {:?}; expected .glb, .gltf, .ply or .obj",
                    other.unwrap_or("")
                ),
            )),
        }
    }

    /// The up axis files of this format use unless told otherwise.
    pub fn default_up(self) -> UpAxis {
        match self {
            MeshFormat::Gltf => UpAxis::Y,
            MeshFormat::Ply | MeshFormat::Obj => UpAxis::Z,
        }
    }
}

/// How to interpret a mesh file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadOptions {
    /// Up axis of the file; `None` uses the format's default.
    pub up: Option<UpAxis>,
    /// Multiplier taking file units to metres (e.g. 0.001 for millimetres).
    pub scale: f32,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            up: None,
            scale: 1.0,
        }
    }
}

/// Loads and validates a mesh file.
pub fn load_mesh(path: &Path, options: &LoadOptions) -> Result<(TriangleMesh, MeshStats)> {
    let format = MeshFormat::from_path(path)?;
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(Error::mesh(
            path,
            format!(
                "file is {} bytes, more than the {MAX_FILE_BYTES}-byte limit",
                meta.len()
            ),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    load_mesh_bytes(&bytes, format, path, path.parent(), options)
}

/// Loads and validates a mesh from bytes. `origin` names it in errors;
/// `base_dir` resolves external glTF buffers (`None` forbids them).
pub fn load_mesh_bytes(
    bytes: &[u8],
    format: MeshFormat,
    origin: &Path,
    base_dir: Option<&Path>,
    options: &LoadOptions,
) -> Result<(TriangleMesh, MeshStats)> {
    if !(options.scale.is_finite() && options.scale > 0.0) {
        return Err(Error::invalid(
            "--scale",
            format!("must be a positive finite number, got {}", options.scale),
        ));
    }
    let mut mesh = match format {
        MeshFormat::Gltf => load_gltf::parse(bytes, origin, base_dir)?,
        MeshFormat::Ply => load_ply::parse(bytes, origin)?,
        MeshFormat::Obj => load_obj::parse(bytes, origin)?,
    };
    let up = options.up.unwrap_or(format.default_up());
    let world_from_file =
        Affine3A::from_mat3(up.world_from_file() * Mat3::from_diagonal(Vec3::splat(options.scale)));
    mesh.transform(world_from_file);
    mesh.validated(&origin.display().to_string())
}
