//! The Redwood / Open3D RGB-D layout: `depth/*.png` (16-bit, millimetres),
//! one `.log` trajectory with a `world_from_camera` per depth image in name
//! order (`trajectory.log` when there are several), and Open3D
//! `camera*.json` intrinsics (or `--intrinsics`). Camera frames are optical.

use std::path::{Path, PathBuf};

use glam::Mat4;

use super::depth_png::read_depth_png;
use super::intrinsics::read_open3d_json;
use super::trajectory::parse_redwood_log;
use super::{Camera, FrameData, FrameSource, LogFrame, LogOptions, files_with_extensions};
use crate::error::{Error, Result};
use crate::sensor::depth::DepthImage;

/// Redwood depth units: millimetres.
pub const REDWOOD_UNITS_PER_M: f32 = 1000.0;

/// The trajectory of a Redwood folder: `trajectory.log`, else its only `.log`.
pub fn find_trajectory(dir: &Path) -> Result<PathBuf> {
    let named = dir.join("trajectory.log");
    if named.is_file() {
        return Ok(named);
    }
    let logs = files_with_extensions(dir, &["log"])?;
    match logs.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(Error::invalid(
            dir.display().to_string(),
            "no .log trajectory (Redwood layout: depth/ and trajectory.log)",
        )),
        _ => Err(Error::invalid(
            dir.display().to_string(),
            "several .log files and none named trajectory.log: which is the trajectory?",
        )),
    }
}

/// An opened Redwood folder.
#[derive(Debug)]
pub struct RedwoodLog {
    dir: PathBuf,
    depth_files: Vec<PathBuf>,
    world_from_camera: Vec<Mat4>,
    camera: Camera,
    max_depth_m: f32,
    units_per_m: f32,
}

impl RedwoodLog {
    /// Lists the folder and reads trajectory and intrinsics; depth images
    /// are decoded frame by frame.
    pub fn open(dir: &Path, opts: &LogOptions) -> Result<Self> {
        let depth_dir = dir.join("depth");
        if !depth_dir.is_dir() {
            return Err(Error::invalid(
                depth_dir.display().to_string(),
                "missing (Redwood layout: a depth/ folder of 16-bit PNGs)",
            ));
        }
        let depth_files = files_with_extensions(&depth_dir, &["png"])?;
        if depth_files.is_empty() {
            return Err(Error::invalid(
                depth_dir.display().to_string(),
                "no .png depth images",
            ));
        }
        let traj = find_trajectory(dir)?;
        let poses = parse_redwood_log(&traj, &super::read_text(&traj)?)?;
        if poses.len() != depth_files.len() {
            return Err(Error::invalid(
                traj.display().to_string(),
                format!(
                    "{} poses for {} depth images in {}; expected one pose per image",
                    poses.len(),
                    depth_files.len(),
                    depth_dir.display()
                ),
            ));
        }
        let world_from_camera = poses
            .iter()
            .enumerate()
            .map(|(i, m)| opts.world_from_camera(*m, &format!("{} frame {i}", traj.display())))
            .collect::<Result<Vec<_>>>()?;
        let camera = match opts.pinhole {
            Some(p) => Camera::Pinhole(p),
            None => {
                let json = files_with_extensions(dir, &["json"])?
                    .into_iter()
                    .find(|p| {
                        p.file_name()
                            .is_some_and(|n| n.to_string_lossy().starts_with("camera"))
                    })
                    .ok_or_else(|| {
                        Error::invalid(
                            dir.display().to_string(),
                            "no camera*.json intrinsics; give --intrinsics fx,fy,cx,cy \
                             (PrimeSense default: 525,525,319.5,239.5)",
                        )
                    })?;
                let (w, h, pin) = read_open3d_json(&json)?;
                Camera::Sized(pin.intrinsics(w, h, opts.max_depth_m)?)
            }
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            depth_files,
            world_from_camera,
            camera,
            max_depth_m: opts.max_depth_m,
            units_per_m: opts.depth_units_per_m.unwrap_or(REDWOOD_UNITS_PER_M),
        })
    }
}

impl FrameSource for RedwoodLog {
    fn describe(&self) -> String {
        format!("Redwood folder {}", self.dir.display())
    }

    fn len(&self) -> usize {
        self.depth_files.len()
    }

    fn frame_file(&self, i: usize) -> PathBuf {
        self.depth_files[i].clone()
    }

    fn frame(&self, i: usize) -> Result<LogFrame> {
        let path = &self.depth_files[i];
        let png = read_depth_png(path, self.units_per_m, self.max_depth_m)?;
        let k = self
            .camera
            .for_image(path, png.width, png.height, self.max_depth_m)?;
        Ok(LogFrame {
            timestamp_s: i as f64,
            file: path.display().to_string(),
            data: FrameData::Depth(DepthImage {
                depth_m: png.depth_m,
                intrinsics: k,
                world_from_camera: self.world_from_camera[i],
            }),
        })
    }
}
