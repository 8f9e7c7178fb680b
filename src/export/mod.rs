//! Files scage writes: PNG images, depth PNGs and point clouds (PLY); scene
//! meshes are written by `scene::write_ply` / `scene::write_glb`.
//! Every writer creates parent folders and writes atomically (temp file + rename),
//! so an interrupted run never leaves a half-written file behind.

pub mod depth_png;
pub mod palette;
pub mod plot;
pub mod ply;
pub mod splat;

use std::path::Path;

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically, creating parent folders.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = path.with_extension(format!(
        "{}.tmp{}",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// PNG bytes of an 8-bit RGB or 16-bit grayscale image (native-endian samples).
pub fn encode_png(
    width: u32,
    height: u32,
    color: image::ExtendedColorType,
    data: &[u8],
) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(data, width, height, color)
        .map_err(|e| Error::decode("png", "encoding", e))?;
    Ok(out)
}

/// Writes an 8-bit RGB image (rows top to bottom) as PNG.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_atomic(
        path,
        &encode_png(width, height, image::ExtendedColorType::Rgb8, rgb)?,
    )
}
