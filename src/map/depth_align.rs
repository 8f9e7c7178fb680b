//! Scale alignment of a depth frame to the robot's map before it is
//! integrated (beyond the paper; off unless asked for).
//!
//! Monocular metric depth (the paper's SCAGE*, `sim::noise`) is wrong by a
//! factor common to the whole frame, a few per cent, that changes from frame
//! to frame. Integrated as measured, every frame puts a wall at another
//! depth: on noisy depth the interior walls of `proc:large` end up 0.5 m
//! thick (10 voxels) against 2 voxels on clean depth (docs/benchmarks.md,
//! 2026-12-22). The robot's pose is known, so the part of the frame that
//! sees surfaces already in the map says how far off this frame's scale is.
//!
//! The estimate: every P̃ point (a mean return, world frame) is projected
//! into the frame; where the pixel it falls on has a return whose z-depth
//! is within `max_rel_error` of the point's, the ratio `z_point / z_pixel`
//! is one sample. The frame's correction is the median of the samples; with
//! fewer than `min_samples` (the first frame, a view into an unseen room)
//! the frame is left as it is. Points of P̃ are compared pixel by pixel
//! rather than by casting rays through the occupancy grid, because a ray's
//! first occupied voxel is biased by up to a voxel along the ray (a floor
//! seen at a grazing angle: several centimetres), while a mean return lies
//! on the surface. A point the frame cannot see (behind the pixel's
//! surface) is rejected by the same gate as long as it lies farther than
//! `max_rel_error` behind it; those within the gate push the median up on
//! noisy maps, where a wall's samples spread over several per cent, which
//! is why the gate is narrow and only part of the correction is applied.
//!
//! The map's scale is that of the frames before, so a frame is made to
//! agree with the map, not with the world: only part of the correction is
//! applied (`strength`), so that the frames' own zero-mean errors keep the
//! map anchored. The Chamfer distance against ground truth says whether
//! that is better than no alignment (docs/benchmarks.md). Only a frame-wide
//! factor (or a coarse field of tiles) is estimated: most of the warp and
//! all of the per-pixel noise stay.

use glam::{Mat4, Vec3};

use super::voxel_map_cpu::CpuVoxelMap;
use crate::error::{Error, Result};
use crate::sensor::depth::DepthImage;

/// Settings of [`estimate_scale`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DepthAlignConfig {
    /// Largest |z_point / z_pixel − 1| a sample may have. 0.08 is about 2.4
    /// standard deviations of the default noise model's frame-wide error
    /// (3 % scale, 1.4 % rms warp), so most of a frame's own error passes.
    /// A wider gate lets in more of the surfaces the pixel's surface hides
    /// (all of them farther, so the median is pushed up): on noisy
    /// `proc:dev-two-bed` the map's scale came out 1.3 % too large with
    /// 0.15 against 0.7 % with 0.08; on clean depth both are within 0.01 %
    /// (2026-12-22, docs/benchmarks.md; proc-dev).
    pub max_rel_error: f32,
    /// Fewer samples than this: no correction.
    pub min_samples: usize,
    /// The image is cut into `tiles × tiles` tiles; each with at least
    /// `min_tile_samples` samples gets its own median, the others the
    /// frame's, and the correction is interpolated bilinearly between tile
    /// centres: a low-frequency field for the estimator's warp. 1: one
    /// factor for the whole frame.
    pub tiles: u32,
    /// Samples a tile needs for its own median.
    pub min_tile_samples: usize,
    /// Fraction of the measured correction applied, in log space (the
    /// factor used is `median^strength`). With 1 every frame is made to
    /// agree with the frames before it, so any bias of the estimate adds up
    /// frame after frame: with the 0.15 gate the map's scale drifted from
    /// 1.00 to 1.02 over 120 steps of noisy `proc:dev-two-bed`. Below 1 the
    /// frame keeps part of its own (zero-mean) error, which bounds that
    /// drift at about `strength / (1 − strength)` times the bias. 0.5 trusts
    /// the map as much as the frame (set by that reasoning; proc-dev).
    pub strength: f32,
}

impl Default for DepthAlignConfig {
    fn default() -> Self {
        Self {
            max_rel_error: 0.08,
            min_samples: 200,
            tiles: 1,
            min_tile_samples: 50,
            strength: 0.5,
        }
    }
}

impl DepthAlignConfig {
    /// Rejects a gate outside (0, 1) and a sample floor of 0, naming the field.
    pub fn validate(&self) -> Result<()> {
        let checks = [
            (
                "max_rel_error",
                self.max_rel_error > 0.0 && self.max_rel_error < 1.0,
                self.max_rel_error.to_string(),
                "a fraction in (0, 1)",
            ),
            (
                "min_samples",
                self.min_samples > 0,
                self.min_samples.to_string(),
                "at least 1",
            ),
            (
                "strength",
                self.strength > 0.0 && self.strength <= 1.0,
                self.strength.to_string(),
                "a fraction in (0, 1]",
            ),
            (
                "tiles",
                (1..=64).contains(&self.tiles),
                self.tiles.to_string(),
                "1..=64",
            ),
        ];
        match checks.into_iter().find(|c| !c.1) {
            Some((field, _, value, expected)) => Err(Error::invalid(
                format!("depth_align.{field}"),
                format!("{value}; expected {expected}"),
            )),
            None => Ok(()),
        }
    }
}

/// What [`estimate_scale`] found for one frame: the factors to apply.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScaleEstimate {
    /// The frame's factor: the median of all samples to the power
    /// `strength` (1 when not aligned).
    pub scale: f32,
    /// Each tile's factor, row-major (`tiles × tiles`; one entry, `scale`,
    /// for a single tile).
    pub tile_scales: Vec<f32>,
    /// Tiles per side.
    pub tiles: u32,
    /// Samples that passed the gate.
    pub samples: usize,
    /// Whether there were enough samples to use `scale`.
    pub aligned: bool,
}

/// The factor that brings `frame`'s depths onto the map's P̃ (see the
/// module doc). Deterministic: the median does not depend on the order the
/// map's points are visited in.
pub fn estimate_scale(
    frame: &DepthImage,
    map: &CpuVoxelMap,
    cfg: &DepthAlignConfig,
) -> Result<ScaleEstimate> {
    cfg.validate()?;
    let camera_from_world: Mat4 = frame.world_from_camera.inverse();
    let k = &frame.intrinsics;
    let voxel = map.voxel_size();
    let (lo, hi) = (1.0 - cfg.max_rel_error, 1.0 + cfg.max_rel_error);
    let tiles = cfg.tiles;
    let tile_of = |uc: f32, vc: f32| {
        let tu = ((uc / k.width as f32 * tiles as f32) as u32).min(tiles - 1);
        let tv = ((vc / k.height as f32 * tiles as f32) as u32).min(tiles - 1);
        (tv * tiles + tu) as usize
    };
    let samples: Vec<(usize, f32)> = map
        .points
        .iter()
        .filter(|(_, p)| p.count > 0)
        .filter_map(|(v, p)| {
            let c: Vec3 = camera_from_world.transform_point3(p.mean_return(*v, voxel));
            if c.z <= 0.0 || c.z > k.max_depth_m * hi {
                return None;
            }
            let (uc, vc) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
            if !(uc >= 0.0 && vc >= 0.0 && uc < k.width as f32 && vc < k.height as f32) {
                return None;
            }
            let d = frame.at(uc as u32, vc as u32);
            if !(d.is_finite() && d > 0.0) {
                return None;
            }
            let r = c.z / d;
            (lo..=hi).contains(&r).then_some((tile_of(uc, vc), r))
        })
        .collect();
    let count = samples.len();
    let tile_count = (tiles * tiles) as usize;
    if count < cfg.min_samples {
        return Ok(ScaleEstimate {
            scale: 1.0,
            tile_scales: vec![1.0; tile_count],
            tiles,
            samples: count,
            aligned: false,
        });
    }
    // powf(m, 1) is m exactly, so strength 1 applies the median as it is.
    let damp = |m: f32| m.powf(cfg.strength);
    let mut all: Vec<f32> = samples.iter().map(|s| s.1).collect();
    let scale = damp(median(&mut all));
    let mut per_tile: Vec<Vec<f32>> = vec![Vec::new(); tile_count];
    for (t, r) in samples {
        per_tile[t].push(r);
    }
    let tile_scales = per_tile
        .iter_mut()
        .map(|rs| {
            if tile_count > 1 && rs.len() >= cfg.min_tile_samples {
                damp(median(rs))
            } else {
                scale
            }
        })
        .collect();
    Ok(ScaleEstimate {
        scale,
        tile_scales,
        tiles,
        samples: count,
        aligned: true,
    })
}

/// The middle value (the upper one of an even count); `values` is reordered.
fn median(values: &mut [f32]) -> f32 {
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f32::total_cmp).1
}

impl ScaleEstimate {
    /// The factor at pixel (u, v): bilinear between tile centres, the
    /// nearest tile's value beyond the outer centres.
    pub fn factor_at(&self, u: u32, v: u32, width: u32, height: u32) -> f32 {
        let n = self.tiles as usize;
        if n == 1 {
            return self.scale;
        }
        // Continuous tile coordinate whose integer points are tile centres.
        let axis = |p: u32, size: u32| {
            let t = ((p as f32 + 0.5) / size as f32 * n as f32 - 0.5).clamp(0.0, (n - 1) as f32);
            let i = (t as usize).min(n - 2);
            (i, t - i as f32)
        };
        let (iu, fu) = axis(u, width);
        let (iv, fv) = axis(v, height);
        let at = |r: usize, c: usize| self.tile_scales[r * n + c];
        let top = at(iv, iu) * (1.0 - fu) + at(iv, iu + 1) * fu;
        let bottom = at(iv + 1, iu) * (1.0 - fu) + at(iv + 1, iu + 1) * fu;
        top * (1.0 - fv) + bottom * fv
    }
}

/// `frame` with every return multiplied by the estimate's factor at its
/// pixel; no-return (0) and failed (NaN) pixels stay as they are.
pub fn scaled(frame: &DepthImage, est: &ScaleEstimate) -> DepthImage {
    let (w, h) = (frame.width(), frame.height());
    let depth_m = frame
        .depth_m
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            if d.is_finite() && d > 0.0 {
                d * est.factor_at(i as u32 % w, i as u32 / w, w, h)
            } else {
                d
            }
        })
        .collect();
    DepthImage {
        depth_m,
        intrinsics: frame.intrinsics,
        world_from_camera: frame.world_from_camera,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapConfig;
    use crate::sensor::back_project::back_project_cpu;
    use crate::sensor::camera::{Intrinsics, Pose};

    /// z-depth of the wall (the plane x = 2.52) from the camera at x = 0.5
    /// looking along +x: the same for every pixel.
    const WALL_DEPTH_M: f32 = 2.02;

    /// A 64 × 64 frame of that wall, its depths multiplied by `scale`,
    /// from a camera turned by `yaw_rad` (0: facing the wall).
    fn wall_frame(scale: f32, yaw_rad: f32) -> DepthImage {
        let intrinsics = Intrinsics::from_fov(64, 64, 77.32f32.to_radians(), 5.0);
        let pose = Pose::new(Vec3::new(0.5, 0.0, 1.0), yaw_rad, 0.0);
        let world_from_camera = pose.world_from_camera();
        let depth_m = (0..intrinsics.pixel_count())
            .map(|i| {
                let (u, v) = (i as u32 % 64, i as u32 / 64);
                let dir = world_from_camera.transform_vector3(intrinsics.ray_dir_camera(u, v));
                let z = if dir.x > 0.0 {
                    (2.52 - 0.5) / dir.x
                } else {
                    0.0
                };
                if z > 0.0 && z <= intrinsics.max_depth_m {
                    z * scale
                } else {
                    0.0
                }
            })
            .collect();
        DepthImage {
            depth_m,
            intrinsics,
            world_from_camera,
        }
    }

    /// The default settings with the whole correction applied.
    fn full() -> DepthAlignConfig {
        DepthAlignConfig {
            strength: 1.0,
            ..Default::default()
        }
    }

    fn uniform(scale: f32) -> ScaleEstimate {
        ScaleEstimate {
            scale,
            tile_scales: vec![scale],
            tiles: 1,
            samples: 0,
            aligned: true,
        }
    }

    fn map_of(frame: &DepthImage) -> CpuVoxelMap {
        let mut map = CpuVoxelMap::new(MapConfig::default()).unwrap();
        let ends = back_project_cpu(std::slice::from_ref(frame), true).unwrap();
        let origin = frame.world_from_camera.w_axis.truncate();
        map.integrate_frame(&ends, origin).unwrap();
        map
    }

    #[test]
    fn a_frame_off_by_a_scale_is_brought_back_onto_the_map() {
        let map = map_of(&wall_frame(1.0, 0.0));
        for off in [0.96f32, 1.04, 1.07] {
            let frame = wall_frame(off, 0.0);
            let est = estimate_scale(&frame, &map, &full()).unwrap();
            assert!(est.aligned && est.samples >= 1000, "{off}: {est:?}");
            // The P̃ points are mean returns in 1/16-voxel cells: 3 mm.
            assert!((est.scale * off - 1.0).abs() < 0.003, "{off}: {est:?}");
            let fixed = scaled(&frame, &est);
            let centre = fixed.at(32, 32);
            assert!((centre - WALL_DEPTH_M).abs() < 0.01, "{off}: {centre}");
        }
    }

    #[test]
    fn a_partial_strength_applies_that_fraction_of_the_correction_in_log_space() {
        let map = map_of(&wall_frame(1.0, 0.0));
        let frame = wall_frame(1.06, 0.0);
        let cfg = DepthAlignConfig {
            strength: 0.5,
            tiles: 2,
            ..Default::default()
        };
        let est = estimate_scale(&frame, &map, &cfg).unwrap();
        let half = (1.0f32 / 1.06).sqrt();
        assert!((est.scale - half).abs() < 0.002, "{est:?}");
        for t in &est.tile_scales {
            assert!((t - half).abs() < 0.003, "{est:?}");
        }
    }

    #[test]
    fn a_frame_that_agrees_with_the_map_is_left_at_scale_one() {
        let frame = wall_frame(1.0, 0.0);
        let est = estimate_scale(&frame, &map_of(&frame), &DepthAlignConfig::default()).unwrap();
        assert!(est.aligned);
        assert!((est.scale - 1.0).abs() < 0.003, "{est:?}");
    }

    #[test]
    fn without_enough_of_the_map_in_view_the_frame_is_not_corrected() {
        let map = map_of(&wall_frame(1.0, 0.0));
        let cfg = DepthAlignConfig::default();
        // An empty map: the first frame of an episode.
        let empty = CpuVoxelMap::new(MapConfig::default()).unwrap();
        let est = estimate_scale(&wall_frame(1.05, 0.0), &empty, &cfg).unwrap();
        assert_eq!((est.scale, est.samples, est.aligned), (1.0, 0, false));
        // Turned away from the only surface the map has.
        let est = estimate_scale(&wall_frame(1.05, std::f32::consts::PI), &map, &cfg).unwrap();
        assert_eq!((est.scale, est.samples, est.aligned), (1.0, 0, false));
        // Something 30 % nearer than the mapped wall hides it: no sample
        // passes the gate, so it is not read as a 30 % scale error.
        let est = estimate_scale(&wall_frame(0.7, 0.0), &map, &cfg).unwrap();
        assert!(!est.aligned && est.samples == 0, "{est:?}");
        // The returns of a scaled frame keep their no-return pixels.
        let mut frame = wall_frame(1.0, 0.0);
        frame.depth_m[0] = 0.0;
        frame.depth_m[1] = f32::NAN;
        let out = scaled(&frame, &uniform(1.1));
        assert_eq!(out.depth_m[0], 0.0);
        assert!(out.depth_m[1].is_nan());
        assert!((out.depth_m[2] - frame.depth_m[2] * 1.1).abs() < 1e-6);
    }

    #[test]
    fn tiles_take_their_own_factor_and_borrow_the_frames_without_samples() {
        let map = map_of(&wall_frame(1.0, 0.0));
        // Left half 5 % too far, right half 3 % too near; the top right
        // quadrant has no returns at all.
        let mut frame = wall_frame(1.0, 0.0);
        for (i, d) in frame.depth_m.iter_mut().enumerate() {
            let (u, v) = (i % 64, i / 64);
            *d *= if u < 32 { 1.05 } else { 0.97 };
            if u >= 32 && v < 32 {
                *d = 0.0;
            }
        }
        let cfg = DepthAlignConfig { tiles: 2, ..full() };
        let est = estimate_scale(&frame, &map, &cfg).unwrap();
        let near = |a: f32, b: f32| (a - b).abs() < 0.004;
        let t = &est.tile_scales;
        assert!(near(t[0], 1.0 / 1.05) && near(t[2], 1.0 / 1.05), "{est:?}");
        assert!(near(t[3], 1.0 / 0.97), "{est:?}");
        // Two thirds of the samples are on the left (the top right has
        // none): the frame's median is a left one, and the empty tile takes it.
        assert_eq!(t[1], est.scale);
        assert!(near(est.scale, 1.0 / 1.05), "{est:?}");
        // Beyond the outer tile centres the nearest tile's factor holds;
        // halfway between two centres it is their mean.
        assert_eq!(est.factor_at(0, 63, 64, 64), t[2]);
        assert_eq!(est.factor_at(63, 63, 64, 64), t[3]);
        let mid = est.factor_at(31, 63, 64, 64) * 0.5 + est.factor_at(32, 63, 64, 64) * 0.5;
        assert!(near(mid, 0.5 * (t[2] + t[3])), "{mid}");
        let fixed = scaled(&frame, &est);
        assert!((fixed.at(2, 60) - WALL_DEPTH_M).abs() < 0.01);
        assert!((fixed.at(61, 60) - WALL_DEPTH_M).abs() < 0.01);
    }

    #[test]
    fn bad_settings_are_one_error_naming_the_field() {
        let frame = wall_frame(1.0, 0.0);
        let map = map_of(&frame);
        let with = |set: fn(&mut DepthAlignConfig)| {
            let mut cfg = DepthAlignConfig::default();
            set(&mut cfg);
            cfg
        };
        for (cfg, field) in [
            (with(|c| c.max_rel_error = 0.0), "max_rel_error"),
            (with(|c| c.min_samples = 0), "min_samples"),
            (with(|c| c.tiles = 0), "tiles"),
            (with(|c| c.strength = 1.5), "strength"),
        ] {
            let err = estimate_scale(&frame, &map, &cfg).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
    }
}
