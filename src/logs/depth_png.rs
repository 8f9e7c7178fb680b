//! 16-bit depth PNGs of sensor logs (TUM RGB-D, Redwood, ScanNet exports)
//! to z-depth in metres, with the sensor's range applied.

use std::path::Path;

use crate::error::Result;

/// A decoded depth PNG: z-depth per pixel, metres, row-major, 0 where the
/// sensor reported nothing (stored 0) or beyond `max_depth_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthPng {
    pub width: u32,
    pub height: u32,
    pub depth_m: Vec<f32>,
}

/// Reads `path`, a single-channel 16-bit PNG holding depth in
/// `units_per_m` (TUM: 5000, millimetres: 1000); returns beyond
/// `max_depth_m` become 0. Any other encoding is an error naming the file.
pub fn read_depth_png(path: &Path, units_per_m: f32, max_depth_m: f32) -> Result<DepthPng> {
    let (width, height, mut depth_m) = crate::export::depth_png::read_depth_png(path, units_per_m)?;
    for z in &mut depth_m {
        if *z > max_depth_m {
            *z = 0.0;
        }
    }
    Ok(DepthPng {
        width,
        height,
        depth_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::depth_png::write_depth_png;

    #[test]
    fn depth_round_trips_in_millimetres_and_drops_beyond_range() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        write_depth_png(&p, 3, 1, &[0.0, 1.234, 6.0], 1000.0).unwrap();
        let d = read_depth_png(&p, 1000.0, 5.0).unwrap();
        assert_eq!((d.width, d.height), (3, 1));
        assert_eq!(d.depth_m[0], 0.0);
        assert!((d.depth_m[1] - 1.234).abs() < 1e-6);
        assert_eq!(d.depth_m[2], 0.0, "6 m is beyond the 5 m range");
    }

    #[test]
    fn an_eight_bit_or_truncated_png_is_one_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let p8 = dir.path().join("eight.png");
        image::GrayImage::new(4, 4).save(&p8).unwrap();
        let e = read_depth_png(&p8, 1000.0, 5.0).unwrap_err().to_string();
        assert!(e.contains("eight.png") && e.contains("16-bit"), "{e}");

        let good = dir.path().join("good.png");
        write_depth_png(&good, 8, 8, &[1.0; 64], 1000.0).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let cut = dir.path().join("cut.png");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_depth_png(&cut, 1000.0, 5.0).unwrap_err().to_string();
        assert!(e.contains("cut.png"), "{e}");
        let e = read_depth_png(&dir.path().join("none.png"), 1000.0, 5.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.png"), "{e}");
    }
}
