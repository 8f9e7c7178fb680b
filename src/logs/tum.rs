//! The TUM RGB-D layout: `depth.txt` (`timestamp file` per line), 16-bit
//! depth PNGs at 5000 units per metre, and a trajectory of
//! `timestamp tx ty tz qx qy qz qw` lines (`groundtruth.txt`, or
//! `--trajectory`), associated with the depth frames by nearest timestamp
//! within a tolerance. Camera frames are optical.

use std::path::{Path, PathBuf};

use glam::Mat4;

use super::depth_png::read_depth_png;
use super::intrinsics::Pinhole;
use super::trajectory::{nearest_pose, parse_tum_trajectory};
use super::{Camera, FrameData, FrameSource, LogFrame, LogOptions, read_text, required_file};
use crate::error::{Error, Result};
use crate::sensor::depth::DepthImage;

/// TUM depth units per metre.
pub const TUM_UNITS_PER_M: f32 = 5000.0;

/// The calibrations TUM publishes for its three sensors (pixels, OpenCV
/// convention), picked by `freiburg1|2|3` in the folder name.
pub fn tum_calibration(dir: &Path) -> Option<(&'static str, Pinhole)> {
    let name = dir
        .canonicalize()
        .ok()?
        .file_name()?
        .to_string_lossy()
        .to_lowercase();
    let table = [
        ("freiburg1", 517.3, 516.5, 318.6, 255.3),
        ("freiburg2", 520.9, 521.0, 325.1, 249.7),
        ("freiburg3", 535.4, 539.2, 320.1, 247.6),
    ];
    table
        .into_iter()
        .find(|(key, ..)| name.contains(key))
        .map(|(key, fx, fy, cx, cy)| (key, Pinhole { fx, fy, cx, cy }))
}

/// An opened TUM RGB-D folder: the depth frames that have a pose.
#[derive(Debug)]
pub struct TumLog {
    dir: PathBuf,
    /// (timestamp, depth file, world_from_camera) in time order.
    frames: Vec<(f64, PathBuf, Mat4)>,
    camera: Camera,
    units_per_m: f32,
    max_depth_m: f32,
    /// Depth frames dropped for want of a pose within the tolerance.
    pub unmatched: usize,
}

impl TumLog {
    pub fn open(dir: &Path, opts: &LogOptions) -> Result<Self> {
        let list = required_file(
            dir,
            "depth.txt",
            "TUM layout: timestamp and depth file per line",
        )?;
        let traj = match &opts.trajectory {
            Some(p) => p.clone(),
            None => required_file(
                dir,
                "groundtruth.txt",
                "TUM layout: a trajectory; give another with --trajectory",
            )?,
        };
        let poses = parse_tum_trajectory(&traj, &read_text(&traj)?)?;
        let mut frames = Vec::new();
        let mut unmatched = 0;
        for (i, line) in read_text(&list)?.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut parts = line.split_whitespace();
            let (Some(t), Some(file), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(Error::invalid(
                    format!("{}:{}", list.display(), i + 1),
                    "expected: timestamp depth_file",
                ));
            };
            let t: f64 = t
                .parse()
                .ok()
                .filter(|t: &f64| t.is_finite())
                .ok_or_else(|| {
                    Error::invalid(
                        format!("{}:{}", list.display(), i + 1),
                        format!("timestamp {t:?} is not a number"),
                    )
                })?;
            match nearest_pose(&poses, t, opts.max_time_diff_s) {
                Some(p) => {
                    let what = format!("{} pose at {:.4} s", traj.display(), p.timestamp_s);
                    let m = opts.world_from_camera(p.world_from_camera, &what)?;
                    frames.push((t, dir.join(file), m));
                }
                None => unmatched += 1,
            }
        }
        if frames.is_empty() {
            return Err(Error::invalid(
                list.display().to_string(),
                format!(
                    "no depth frame has a pose in {} within {} s ({unmatched} unmatched); \
                     check the clocks or raise --max-time-diff",
                    traj.display(),
                    opts.max_time_diff_s
                ),
            ));
        }
        frames.sort_by(|a, b| a.0.total_cmp(&b.0));
        let camera = match opts.pinhole {
            Some(p) => Camera::Pinhole(p),
            None => Camera::Pinhole(tum_calibration(dir).map(|(_, p)| p).ok_or_else(|| {
                Error::invalid(
                    dir.display().to_string(),
                    "no intrinsics: the folder name names no TUM sensor (freiburg1/2/3); \
                     give --intrinsics fx,fy,cx,cy",
                )
            })?),
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            frames,
            camera,
            units_per_m: opts.depth_units_per_m.unwrap_or(TUM_UNITS_PER_M),
            max_depth_m: opts.max_depth_m,
            unmatched,
        })
    }
}

impl FrameSource for TumLog {
    fn describe(&self) -> String {
        format!("TUM RGB-D folder {}", self.dir.display())
    }

    fn len(&self) -> usize {
        self.frames.len()
    }

    fn frame_file(&self, i: usize) -> PathBuf {
        self.frames[i].1.clone()
    }

    fn frame(&self, i: usize) -> Result<LogFrame> {
        let (t, path, world_from_camera) = &self.frames[i];
        let png = read_depth_png(path, self.units_per_m, self.max_depth_m)?;
        let k = self
            .camera
            .for_image(path, png.width, png.height, self.max_depth_m)?;
        Ok(LogFrame {
            timestamp_s: *t,
            file: path.display().to_string(),
            data: FrameData::Depth(DepthImage {
                depth_m: png.depth_m,
                intrinsics: k,
                world_from_camera: *world_from_camera,
            }),
        })
    }
}
