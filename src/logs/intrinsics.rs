//! Pinhole intrinsics as data sets give them: Open3D's `camera_*.json`
//! (`width`, `height`, `intrinsic_matrix` column-major) or `fx,fy,cx,cy`
//! on the command line, both with pixel centres at integers (OpenCV); scage's
//! [`Intrinsics`] put them at integer + 0.5, so `cx, cy` gain 0.5 here.

use std::path::Path;

use crate::error::{Error, Result};
use crate::sensor::camera::Intrinsics;

/// OpenCV-convention pinhole parameters, pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinhole {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Pinhole {
    /// scage intrinsics of a `width`×`height` image with range `max_depth_m`.
    pub fn intrinsics(&self, width: u32, height: u32, max_depth_m: f32) -> Result<Intrinsics> {
        let k = Intrinsics {
            width,
            height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx + 0.5,
            cy: self.cy + 0.5,
            max_depth_m,
        };
        k.validate()?;
        Ok(k)
    }

    /// Parses `fx,fy,cx,cy` (pixels, OpenCV convention).
    pub fn parse(s: &str) -> Result<Pinhole> {
        let v: Vec<f32> = s
            .split(',')
            .map(|x| x.trim().parse::<f32>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| Error::invalid("--intrinsics", format!("{s:?}; expected fx,fy,cx,cy")))?;
        if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
            return Err(Error::invalid(
                "--intrinsics",
                format!("{s:?}; expected four finite numbers fx,fy,cx,cy in pixels"),
            ));
        }
        Ok(Pinhole {
            fx: v[0],
            fy: v[1],
            cx: v[2],
            cy: v[3],
        })
    }
}

#[derive(serde::Deserialize)]
struct Open3dCamera {
    width: u32,
    height: u32,
    intrinsic_matrix: [f32; 9],
}

/// Reads Open3D's `PinholeCameraIntrinsic` JSON: (width, height, pinhole).
pub fn read_open3d_json(path: &Path) -> Result<(u32, u32, Pinhole)> {
    let text = super::read_text(path)?;
    let cam: Open3dCamera = serde_json::from_str(&text)
        .map_err(|e| Error::decode(path.display(), "reading Open3D camera intrinsics", e))?;
    // Column-major: [fx, 0, 0, 0, fy, 0, cx, cy, 1].
    let m = cam.intrinsic_matrix;
    Ok((
        cam.width,
        cam.height,
        Pinhole {
            fx: m[0],
            fy: m[4],
            cx: m[6],
            cy: m[7],
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open3d_json_is_column_major_and_centres_shift_by_half_a_pixel() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("camera.json");
        std::fs::write(
            &p,
            r#"{"width": 640, "height": 480, "intrinsic_matrix": [525.0, 0, 0, 0, 520.0, 0, 319.5, 239.5, 1]}"#,
        )
        .unwrap();
        let (w, h, pin) = read_open3d_json(&p).unwrap();
        assert_eq!((w, h), (640, 480));
        assert_eq!(
            (pin.fx, pin.fy, pin.cx, pin.cy),
            (525.0, 520.0, 319.5, 239.5)
        );
        let k = pin.intrinsics(w, h, 5.0).unwrap();
        assert_eq!(
            (k.cx, k.cy),
            (320.0, 240.0),
            "the image centre in scage's convention"
        );
        std::fs::write(&p, r#"{"width": 640}"#).unwrap();
        let e = read_open3d_json(&p).unwrap_err().to_string();
        assert!(e.contains("camera.json"), "{e}");
        assert!(Pinhole::parse("525,525,319.5").is_err());
        assert!(Pinhole::parse("525,525,319.5,x").is_err());
        assert_eq!(Pinhole::parse("1,2,3,4").unwrap().cy, 4.0);
    }
}
