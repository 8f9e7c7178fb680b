//! Depth images as PNG: 16-bit millimetres (lossless, the usual RGB-D
//! convention, 0 = no return) and an 8-bit turbo colour map for viewing.

use std::path::Path;

use super::{encode_png, write_atomic};
use crate::error::{Error, Result};
use crate::sensor::depth::DepthImage;

/// Depth in `units_per_m` (1000: millimetres), saturated to 65535 units;
/// invalid pixels (NaN, ≤ 0) 0.
pub fn depth_to_units(depth_m: &[f32], units_per_m: f32) -> Vec<u16> {
    depth_m
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 {
                (d * units_per_m).round().clamp(1.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect()
}

/// Depth in millimetres, saturated to 65535 mm; invalid pixels 0.
pub fn depth_to_mm(frame: &DepthImage) -> Vec<u16> {
    depth_to_units(&frame.depth_m, 1000.0)
}

/// Writes `depth_m` (metres, row-major) as a 16-bit grayscale PNG in
/// `units_per_m` (1000: millimetres; TUM RGB-D: 5000).
pub fn write_depth_png(
    path: &Path,
    width: u32,
    height: u32,
    depth_m: &[f32],
    units_per_m: f32,
) -> Result<()> {
    if depth_m.len() != (width * height) as usize {
        return Err(Error::invalid(
            path.display().to_string(),
            format!("{} depth values for {width}x{height}", depth_m.len()),
        ));
    }
    let units = depth_to_units(depth_m, units_per_m);
    // The encoder takes 16-bit samples in native byte order (PNG itself stores big-endian).
    let png = encode_png(
        width,
        height,
        image::ExtendedColorType::L16,
        bytemuck::cast_slice(&units),
    )?;
    write_atomic(path, &png)
}

/// Writes a 16-bit grayscale PNG of depth in millimetres.
pub fn write_depth_mm_png(path: &Path, frame: &DepthImage) -> Result<()> {
    write_depth_png(path, frame.width(), frame.height(), &frame.depth_m, 1000.0)
}

/// Colour for a value in [0, 1] on the turbo map.
pub fn turbo(t: f32) -> [u8; 3] {
    let c = colorous::TURBO.eval_continuous(t.clamp(0.0, 1.0) as f64);
    [c.r, c.g, c.b]
}

/// Writes an RGB PNG: turbo colour map over 0..max_depth_m (near = blue), black = no return.
pub fn write_depth_color_png(path: &Path, frame: &DepthImage) -> Result<()> {
    let max = frame.intrinsics.max_depth_m;
    let rgb: Vec<u8> = frame
        .depth_m
        .iter()
        .flat_map(|&d| {
            if d.is_finite() && d > 0.0 {
                turbo(d / max)
            } else {
                [0, 0, 0]
            }
        })
        .collect();
    let png = encode_png(
        frame.width(),
        frame.height(),
        image::ExtendedColorType::Rgb8,
        &rgb,
    )?;
    write_atomic(path, &png)
}

/// Reads a 16-bit millimetre depth PNG back into metres (0 stays 0 = no return).
pub fn read_depth_mm_png(path: &Path) -> Result<(u32, u32, Vec<f32>)> {
    read_depth_png(path, 1000.0)
}

/// Reads a single-channel 16-bit depth PNG holding `units_per_m` units per
/// metre into metres (0 stays 0 = no measurement). Any other encoding
/// (8-bit, colour) is an error naming the file and what it holds.
pub fn read_depth_png(path: &Path, units_per_m: f32) -> Result<(u32, u32, Vec<f32>)> {
    let img =
        image::open(path).map_err(|e| Error::decode(path.display(), "reading a depth PNG", e))?;
    let img = match img {
        image::DynamicImage::ImageLuma16(i) => i,
        other => {
            return Err(Error::invalid(
                path.display().to_string(),
                format!(
                    "depth PNG is {:?}; expected one 16-bit channel (depth units, 0 = no measurement)",
                    other.color()
                ),
            ));
        }
    };
    let (w, h) = img.dimensions();
    let scale = 1.0 / units_per_m;
    Ok((
        w,
        h,
        img.into_raw()
            .into_iter()
            .map(|d| d as f32 * scale)
            .collect(),
    ))
}
