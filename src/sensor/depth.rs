//! One depth frame as a sensor delivers it: z-depth per pixel, the camera's
//! intrinsics and `world_from_camera`. Rendering frames from a scene is the
//! simulator's job (`sim::render`); a real sensor log delivers them too.

use glam::Mat4;

use super::camera::Intrinsics;

/// One depth frame: z-depth in metres per pixel (row-major, v down), 0 = no
/// return within `intrinsics.max_depth_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub depth_m: Vec<f32>,
    pub intrinsics: Intrinsics,
    pub world_from_camera: Mat4,
}

impl DepthImage {
    pub fn width(&self) -> u32 {
        self.intrinsics.width
    }
    pub fn height(&self) -> u32 {
        self.intrinsics.height
    }
    pub fn at(&self, u: u32, v: u32) -> f32 {
        self.depth_m[(v * self.intrinsics.width + u) as usize]
    }
    /// Fraction of pixels with a return.
    pub fn valid_fraction(&self) -> f32 {
        let n = self
            .depth_m
            .iter()
            .filter(|d| d.is_finite() && **d > 0.0)
            .count();
        n as f32 / self.depth_m.len().max(1) as f32
    }
}
