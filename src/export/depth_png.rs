//! Depth images as PNG: 16-bit millimetres (lossless, the usual RGB-D
//! convention, 0 = no return) and an 8-bit turbo colour map for viewing.

use std::path::Path;

use super::{encode_png, write_atomic};
use crate::error::{Error, Result};
use crate::sensor::depth::DepthImage;

/// Depth in millimetres, saturated to 65535 mm; invalid pixels 0.
pub fn depth_to_mm(frame: &DepthImage) -> Vec<u16> {
    frame
        .depth_m
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 {
                (d * 1000.0).round().clamp(1.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect()
}

/// Writes a 16-bit grayscale PNG of depth in millimetres.
pub fn write_depth_mm_png(path: &Path, frame: &DepthImage) -> Result<()> {
    let mm = depth_to_mm(frame);
    // The encoder takes 16-bit samples in native byte order (PNG itself stores big-endian).
    let png = encode_png(
        frame.width(),
        frame.height(),
        image::ExtendedColorType::L16,
        bytemuck::cast_slice(&mm),
    )?;
    write_atomic(path, &png)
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
    let img =
        image::open(path).map_err(|e| Error::decode(path.display(), "reading a depth PNG", e))?;
    let img = match img {
        image::DynamicImage::ImageLuma16(i) => i,
        other => {
            return Err(Error::invalid(
                path.display().to_string(),
                format!(
                    "expected a 16-bit grayscale depth PNG (mm), got {:?}",
                    other.color()
                ),
            ));
        }
    };
    let (w, h) = img.dimensions();
    Ok((
        w,
        h,
        img.into_raw()
            .into_iter()
            .map(|mm| mm as f32 / 1000.0)
            .collect(),
    ))
}
