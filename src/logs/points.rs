//! Point clouds with a sensor origin: PCD (`ascii`, `binary`,
//! `binary_compressed`, read with `pcd-rs`; the header's `VIEWPOINT
//! tx ty tz qw qx qy qz` is the sensor's pose) and PLY points (their
//! `vertex` x, y, z; PLY has no viewpoint, so `--sensor-origin` gives it).
//! One file per frame, in name order, or a single cloud. Points are in the
//! log's world frame, as PCL and OctoMap's `insertPointCloud` take them; the
//! sensor position is where every ray starts. NaN points (the holes of an
//! organised cloud) are skipped, as are points beyond the sensor range.

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use pcd_rs::{DynReader, Field};

use super::{FrameData, FrameSource, LogFrame, LogOptions, files_with_extensions, has_extension};
use crate::error::{Error, Result};

/// Is `path` a `.pcd` or `.ply` file name?
pub fn is_cloud_file(path: &Path) -> bool {
    has_extension(path, &["pcd", "ply"])
}

/// The `.pcd`/`.ply` files directly in `dir`, sorted by name.
pub fn cloud_files(dir: &Path) -> Result<Vec<PathBuf>> {
    files_with_extensions(dir, &["pcd", "ply"])
}

/// A cloud as its file holds it: points and, for PCD, the viewpoint
/// (`log_world_from_sensor`), both in the log's world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RawCloud {
    pub points: Vec<Vec3>,
    pub viewpoint: Option<Mat4>,
    /// Points with a NaN or infinite coordinate, skipped.
    pub non_finite: usize,
}

/// Reads a PCD file: the `x`, `y`, `z` fields (F32 or F64, count 1) of every
/// point and the `VIEWPOINT`.
pub fn read_pcd(path: &Path) -> Result<RawCloud> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    read_pcd_bytes(&bytes, path)
}

/// [`read_pcd`] on the bytes of `path`. A header that promises more points
/// than the bytes can hold is an error before anything is allocated, and a
/// panic inside the PCD library (malformed input it does not check) is
/// caught and reported as an error naming the file.
pub fn read_pcd_bytes(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let bad = |problem: String| Error::invalid(path.display().to_string(), problem);
    let parsed = std::panic::catch_unwind(|| parse_pcd(bytes, path));
    parsed.unwrap_or_else(|_| Err(bad("malformed PCD (the PCD reader failed on it)".into())))
}

/// `binary_compressed` data starts with its compressed and uncompressed
/// sizes (u32 each). pcd-rs allocates the compressed size before reading
/// and transposes the uncompressed data by the header's point layout,
/// slicing past its end when the two disagree (a panic fuzz_pcd found), so
/// both are checked first: the compressed size against the bytes left, the
/// uncompressed size against POINTS × the point's bytes (`expected`).
/// `data` is the offset of the data, just after the header's DATA line.
fn check_compressed_sizes(
    bytes: &[u8],
    data: usize,
    expected: u64,
) -> std::result::Result<(), String> {
    let word = |at: usize| {
        bytes
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let (Some(compressed), Some(uncompressed)) = (word(data), word(data + 4)) else {
        return Err("binary_compressed data shorter than its two size words".into());
    };
    let left = bytes.len() - (data + 8).min(bytes.len());
    if compressed as usize > left {
        return Err(format!(
            "binary_compressed data declares {compressed} compressed bytes, but {left} follow"
        ));
    }
    let empty = compressed == 0 && uncompressed == 0;
    if !empty && u64::from(uncompressed) != expected {
        return Err(format!(
            "binary_compressed data declares {uncompressed} bytes uncompressed; the header's points and fields make {expected}"
        ));
    }
    Ok(())
}

fn parse_pcd(bytes: &[u8], path: &Path) -> Result<RawCloud> {
    let bad = |problem: String| Error::invalid(path.display().to_string(), problem);
    // pcd-rs reads the header line by line up to DATA, so the cursor ends
    // where the data starts, as it does when pcd-rs reads the data itself.
    let mut cursor = std::io::Cursor::new(bytes);
    let header = pcd_rs::PcdMeta::from_reader(&mut cursor)
        .map_err(|e| bad(format!("unreadable PCD header: {e}")))?;
    let data_start = cursor.position() as usize;
    // The PCD spec has POINTS = WIDTH × HEIGHT; pcd-rs sizes binary_compressed
    // data by one and reads it by the other, and panics when they differ
    // (found by fuzz/fuzz_targets/fuzz_pcd.rs).
    if header.width.checked_mul(header.height) != Some(header.num_points) {
        return Err(bad(format!(
            "header declares POINTS {} but WIDTH × HEIGHT = {} × {}; expected them equal",
            header.num_points, header.width, header.height
        )));
    }
    // The declared data cannot exceed what the file's bytes can encode:
    // ascii needs about 2 bytes per value, and LZF (binary_compressed)
    // shrinks data at most ~88-fold (a 3-byte back-reference covers 264
    // bytes); 128 × the file size is a safe bound.
    let point_bytes: u64 = header
        .field_defs
        .iter()
        .map(|f| f.kind.byte_size() as u64 * f.count)
        .sum();
    let limit = (bytes.len() as u64).saturating_mul(128);
    if header.num_points.saturating_mul(point_bytes.max(1)) > limit {
        return Err(bad(format!(
            "header declares {} points, far more than the file's {} bytes can hold",
            header.num_points,
            bytes.len()
        )));
    }
    if header.data == pcd_rs::DataKind::BinaryCompressed {
        check_compressed_sizes(
            bytes,
            data_start,
            header.num_points.saturating_mul(point_bytes),
        )
        .map_err(bad)?;
    }
    let reader = DynReader::from_reader(std::io::Cursor::new(bytes))
        .map_err(|e| bad(format!("unreadable PCD: {e}")))?;
    let meta = reader.meta().clone();
    let index = |axis: &str| {
        meta.field_defs
            .iter()
            .position(|f| f.name == axis && f.count == 1)
            .ok_or_else(|| bad(format!("PCD has no single-valued '{axis}' field")))
    };
    let (ix, iy, iz) = (index("x")?, index("y")?, index("z")?);
    let value = |f: &Field| -> Option<f32> {
        match f {
            Field::F32(v) if v.len() == 1 => Some(v[0]),
            Field::F64(v) if v.len() == 1 => Some(v[0] as f32),
            _ => None,
        }
    };
    let mut points = Vec::with_capacity((meta.num_points as usize).min(bytes.len()));
    let mut non_finite = 0;
    for (i, record) in reader.enumerate() {
        let record = record.map_err(|e| bad(format!("point {i}: {e}")))?;
        let xyz = [ix, iy, iz].map(|k| record.0.get(k).and_then(value));
        let [Some(x), Some(y), Some(z)] = xyz else {
            return Err(bad(format!(
                "point {i}: x, y, z must be F (float) fields of size 4 or 8"
            )));
        };
        let p = Vec3::new(x, y, z);
        if p.is_finite() {
            points.push(p);
        } else {
            non_finite += 1;
        }
    }
    if points.len() + non_finite != meta.num_points as usize {
        return Err(bad(format!(
            "truncated: {} of the {} points the header declares",
            points.len() + non_finite,
            meta.num_points
        )));
    }
    let v = &meta.viewpoint;
    let q = Quat::from_xyzw(v.qx as f32, v.qy as f32, v.qz as f32, v.qw as f32);
    let t = Vec3::new(v.tx as f32, v.ty as f32, v.tz as f32);
    if !(q.is_finite() && t.is_finite()) || (q.length() - 1.0).abs() > 0.01 {
        return Err(bad(format!(
            "VIEWPOINT {} {} {} {} {} {} {}: expected a position and a unit quaternion (qw qx qy qz)",
            v.tx, v.ty, v.tz, v.qw, v.qx, v.qy, v.qz
        )));
    }
    Ok(RawCloud {
        points,
        viewpoint: Some(Mat4::from_rotation_translation(q.normalize(), t)),
        non_finite,
    })
}

/// Reads the `vertex` x, y, z of a PLY file (faces, if any, are ignored).
pub fn read_ply_points(path: &Path) -> Result<RawCloud> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mesh = crate::scene::load_ply::parse(&bytes, path)?;
    let total = mesh.positions.len();
    let points: Vec<Vec3> = mesh
        .positions
        .into_iter()
        .filter(|p| p.is_finite())
        .collect();
    Ok(RawCloud {
        non_finite: total - points.len(),
        points,
        viewpoint: None,
    })
}

/// An opened point-cloud log.
#[derive(Debug)]
pub struct PointCloudLog {
    what: PathBuf,
    files: Vec<PathBuf>,
    opts: LogOptions,
}

impl PointCloudLog {
    /// `path`: one `.pcd`/`.ply` file or a folder of them.
    pub fn open(path: &Path, opts: &LogOptions) -> Result<Self> {
        let files = if path.is_file() {
            vec![path.to_path_buf()]
        } else if path.is_dir() {
            cloud_files(path)?
        } else {
            return Err(Error::invalid(
                path.display().to_string(),
                "missing (a .pcd/.ply point cloud or a folder of them)",
            ));
        };
        if files.is_empty() {
            return Err(Error::invalid(
                path.display().to_string(),
                "no .pcd or .ply point clouds in the folder",
            ));
        }
        if let Some(o) = opts.sensor_origin
            && !o.is_finite()
        {
            return Err(Error::invalid(
                "--sensor-origin",
                format!("{o} is not finite"),
            ));
        }
        Ok(Self {
            what: path.to_path_buf(),
            files,
            opts: opts.clone(),
        })
    }
}

impl FrameSource for PointCloudLog {
    fn describe(&self) -> String {
        format!("point clouds {}", self.what.display())
    }

    fn len(&self) -> usize {
        self.files.len()
    }

    fn frame_file(&self, i: usize) -> PathBuf {
        self.files[i].clone()
    }

    fn frame(&self, i: usize) -> Result<LogFrame> {
        let path = &self.files[i];
        let is_pcd = has_extension(path, &["pcd"]);
        let raw = if is_pcd {
            read_pcd(path)?
        } else {
            read_ply_points(path)?
        };
        let log_pose = match (self.opts.sensor_origin, raw.viewpoint) {
            (Some(o), _) => Mat4::from_translation(o),
            (None, Some(v)) => v,
            (None, None) => {
                return Err(Error::invalid(
                    path.display().to_string(),
                    "a PLY cloud has no viewpoint: give the sensor position with --sensor-origin x,y,z",
                ));
            }
        };
        let what = format!("{} viewpoint", path.display());
        let world_from_sensor = self.opts.world_from_camera(log_pose, &what)?;
        let origin = world_from_sensor.w_axis.truncate();
        let range = self.opts.max_depth_m;
        let points = raw
            .points
            .iter()
            .map(|p| self.opts.world_from_log * *p)
            .filter(|p| p.distance(origin) <= range)
            .collect();
        Ok(LogFrame {
            timestamp_s: i as f64,
            file: path.display().to_string(),
            data: FrameData::Points {
                world_from_sensor,
                points,
                max_range_m: range,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::*;

    fn valid_pcd(kind: pcd_rs::DataKind) -> Vec<u8> {
        use pcd_rs::{DynRecord, Field, Schema, ValueKind, WriterInit};
        let schema = Schema::from_iter([
            ("x", ValueKind::F32, 1),
            ("y", ValueKind::F32, 1),
            ("z", ValueKind::F32, 1),
        ]);
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = WriterInit {
            width: 64,
            height: 1,
            viewpoint: Default::default(),
            data_kind: kind,
            schema: Some(schema),
            version: None,
        }
        .build_from_writer(&mut buf)
        .unwrap();
        for i in 0..64 {
            let v = i as f32 * 0.1;
            w.push(&DynRecord(vec![
                Field::F32(vec![v]),
                Field::F32(vec![1.0]),
                Field::F32(vec![-v]),
            ]))
            .unwrap();
        }
        w.finish().unwrap();
        buf.into_inner()
    }

    /// Fuzz-style: seeded mutations of valid files (flipped bytes, cuts,
    /// a header line replaced) either read or fail with an error naming the
    /// file; none panics or allocates what the header claims unchecked.
    #[test]
    fn mutated_pcd_files_are_errors_not_panics() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.pcd");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let header_lines = [
            "POINTS 99999999999",
            "WIDTH -3",
            "SIZE 4 4",
            "TYPE F F U",
            "COUNT 0 1 1",
            "DATA binary_compressed",
            "VIEWPOINT 0 0 0 nan 0 0 0",
            "FIELDS x x x",
        ];
        let mut errors = 0;
        for kind in [
            pcd_rs::DataKind::Ascii,
            pcd_rs::DataKind::Binary,
            pcd_rs::DataKind::BinaryCompressed,
        ] {
            let good = valid_pcd(kind);
            assert_eq!(read_pcd_bytes(&good, &path).unwrap().points.len(), 64);
            for round in 0..300 {
                let mut bytes = good.clone();
                match round % 3 {
                    0 => {
                        for _ in 0..rng.random_range(1..8) {
                            let i = rng.random_range(0..bytes.len());
                            bytes[i] = rng.random();
                        }
                    }
                    1 => bytes.truncate(rng.random_range(0..bytes.len())),
                    _ => {
                        let text = String::from_utf8_lossy(&bytes).into_owned();
                        let line = header_lines[rng.random_range(0..header_lines.len())];
                        let key = line.split(' ').next().unwrap();
                        let replaced: Vec<String> = text
                            .split('\n')
                            .map(|l| {
                                if l.starts_with(key) {
                                    line.to_string()
                                } else {
                                    l.to_string()
                                }
                            })
                            .collect();
                        bytes = replaced.join("\n").into_bytes();
                    }
                }
                match read_pcd_bytes(&bytes, &path) {
                    Ok(c) => assert!(c.points.iter().all(|p| p.is_finite())),
                    Err(e) => {
                        errors += 1;
                        assert!(e.to_string().contains("m.pcd"), "{e}");
                    }
                }
            }
        }
        assert!(
            errors > 300,
            "most mutations must be caught: {errors} of 900"
        );
    }
}
