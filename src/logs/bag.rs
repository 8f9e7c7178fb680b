//! ROS 2 bags in MCAP (rosbag2's default storage), read with the `mcap`
//! crate and CDR-decoded with `cdr-encoding`; no ROS install.
//!
//! Supported, on named topics:
//! - depth: `sensor_msgs/msg/Image` with encoding `16UC1` (millimetres) or
//!   `32FC1` (metres; NaN = no measurement), little- or big-endian;
//! - intrinsics: `sensor_msgs/msg/CameraInfo` (`k`, pixel centres at
//!   integers as in ROS), the latest one at or before each image (or the
//!   first, for images before any), unless `--intrinsics` is given;
//! - poses: the `/tf` and `/tf_static` trees (`tf2_msgs/msg/TFMessage`),
//!   `world_frame` → the image's `header.frame_id` (an optical frame, as ROS
//!   names `*_optical_frame`), each dynamic link taken at the time nearest
//!   the image within the tolerance; or a `geometry_msgs/msg/PoseStamped`
//!   topic of the camera's pose, nearest in time.
//!
//! Anything else on those topics (another schema, an encoding that is not
//! CDR, a depth encoding other than the two above) is rejected by name.
//! Chunks may be uncompressed or zstd-compressed; lz4 chunks are an error
//! naming the compression (`ros2 bag convert` rewrites them). The bag is
//! read into memory and the depth payloads of its frames stay there (2
//! bytes per pixel for 16UC1).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{DMat4, DQuat, DVec3, Mat4};
use serde::{Deserialize, Serialize};

use super::intrinsics::Pinhole;
use super::{FrameData, FrameSource, LogFrame, LogOptions, files_with_extensions, has_extension};
use crate::error::{Error, Result};
use crate::sensor::camera::Intrinsics;
use crate::sensor::depth::DepthImage;

/// ROS 2 message types scage reads, with their schema names.
pub const IMAGE: &str = "sensor_msgs/msg/Image";
pub const CAMERA_INFO: &str = "sensor_msgs/msg/CameraInfo";
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
pub const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

/// `geometry_msgs/msg/Vector3` and `Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Transform` (and `Pose`: position, orientation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: HeaderStampOnly,
    pub pose: Transform,
}

/// A header whose frame id is read and dropped (PoseStamped's poses are in
/// the world frame the user names).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HeaderStampOnly {
    pub stamp: Time,
}

impl Serialize for HeaderStampOnly {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        Header {
            stamp: self.stamp,
            frame_id: String::new(),
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for HeaderStampOnly {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        Header::deserialize(d).map(|h| HeaderStampOnly { stamp: h.stamp })
    }
}

/// CDR payload of a ROS 2 message: the 4-byte encapsulation header
/// (`00 01` little-endian, `00 00` big-endian, 2 option bytes) then the data.
pub fn decode_cdr<T: for<'de> Deserialize<'de>>(data: &[u8]) -> std::result::Result<T, String> {
    if data.len() < 4 {
        return Err(format!("{} bytes: shorter than the CDR header", data.len()));
    }
    let body = &data[4..];
    let decoded = match (data[0], data[1]) {
        (0, 1) => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        (0, 0) => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        (a, b) => {
            return Err(format!(
                "CDR encapsulation {a:02x} {b:02x}: expected 00 01 or 00 00"
            ));
        }
    };
    decoded.map(|(v, _)| v).map_err(|e| e.to_string())
}

/// CDR bytes (little-endian, with the encapsulation header) of a message:
/// what rosbag2 stores, for writing test bags.
pub fn encode_cdr<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut out = vec![0, 1, 0, 0];
    out.extend(
        cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg).expect("CDR encodes plain structs"),
    );
    out
}

/// Where a bag's camera poses come from.
#[derive(Clone, Debug, PartialEq)]
pub enum BagPoses {
    /// The `/tf` + `/tf_static` tree from `world_frame` to each image's frame.
    Tf { world_frame: String },
    /// A `geometry_msgs/msg/PoseStamped` topic of the camera's optical-frame pose.
    Topic(String),
}

/// Topics of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct BagTopics {
    pub depth: String,
    /// `None`: the depth topic's sibling `camera_info`.
    pub camera_info: Option<String>,
    pub poses: BagPoses,
}

impl BagTopics {
    /// The camera-info topic: given, or `…/camera_info` beside the depth topic.
    pub fn camera_info_topic(&self) -> String {
        self.camera_info
            .clone()
            .unwrap_or_else(|| match self.depth.rsplit_once('/') {
                Some((parent, _)) => format!("{parent}/camera_info"),
                None => "camera_info".to_string(),
            })
    }
}

/// One frame as the bag holds it.
#[derive(Debug)]
struct BagFrame {
    stamp_s: f64,
    image: Image,
    world_from_camera: Mat4,
    intrinsics: Intrinsics,
}

/// An opened bag: its depth frames with their poses and intrinsics.
#[derive(Debug)]
pub struct BagLog {
    path: PathBuf,
    depth_topic: String,
    frames: Vec<BagFrame>,
    /// Depth images dropped for want of a pose within the tolerance.
    pub unmatched: usize,
}

/// A timed rigid transform `parent_from_child`.
#[derive(Clone, Copy, Debug)]
struct Link {
    stamp_s: f64,
    parent_from_child: DMat4,
}

fn transform_matrix(t: &Transform) -> Option<DMat4> {
    let q = DQuat::from_xyzw(t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w);
    let p = DVec3::new(t.translation.x, t.translation.y, t.translation.z);
    ((q.length() - 1.0).abs() < 0.01 && q.is_finite() && p.is_finite())
        .then(|| DMat4::from_rotation_translation(q.normalize(), p))
}

/// The bag file of `path`: a `.mcap` file, or the one `.mcap` in a rosbag2 folder.
pub fn mcap_file(path: &Path) -> Result<PathBuf> {
    if path.is_file() && has_extension(path, &["mcap"]) {
        return Ok(path.to_path_buf());
    }
    let bad = |problem: &str| Error::invalid(path.display().to_string(), problem);
    if !path.is_dir() {
        return Err(bad("not an .mcap file or a rosbag2 folder"));
    }
    let mut found = files_with_extensions(path, &["mcap"])?;
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(bad("no .mcap file in the folder")),
        _ => Err(bad(
            "several .mcap files (a split bag): give one with --frames FILE",
        )),
    }
}

/// The topics `opts` name; without `--depth-topic` the bag's only Image topic.
fn topics(bytes: &[u8], path: &Path, opts: &LogOptions) -> Result<BagTopics> {
    let depth = match &opts.depth_topic {
        Some(t) => t.clone(),
        None => {
            let summary = mcap::Summary::read(bytes).map_err(|e| {
                Error::invalid(
                    path.display().to_string(),
                    format!("not a readable MCAP file: {e}"),
                )
            })?;
            let mut image_topics: Vec<String> = summary
                .map(|s| {
                    s.channels
                        .values()
                        .filter(|c| c.schema.as_ref().is_some_and(|s| s.name == IMAGE))
                        .map(|c| c.topic.clone())
                        .collect()
                })
                .unwrap_or_default();
            image_topics.sort();
            image_topics.dedup();
            match image_topics.as_slice() {
                [one] => one.clone(),
                _ => {
                    return Err(Error::invalid(
                        path.display().to_string(),
                        format!(
                            "name the depth topic with --depth-topic; the bag's {IMAGE} topics: {}",
                            if image_topics.is_empty() {
                                "none".to_string()
                            } else {
                                image_topics.join(", ")
                            }
                        ),
                    ));
                }
            }
        }
    };
    Ok(BagTopics {
        depth,
        camera_info: opts.camera_info_topic.clone(),
        poses: match &opts.pose_topic {
            Some(t) => BagPoses::Topic(t.clone()),
            None => BagPoses::Tf {
                world_frame: opts.tf_world_frame.clone(),
            },
        },
    })
}

impl BagLog {
    /// Reads the bag at `path` (a `.mcap` file). A panic inside the MCAP or
    /// CDR library on malformed input is reported as an error naming the file.
    pub fn open(path: &Path, opts: &LogOptions) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let parsed = std::panic::catch_unwind(|| Self::parse(&bytes, path, opts));
        parsed.unwrap_or_else(|_| {
            Err(Error::invalid(
                path.display().to_string(),
                "malformed bag (the MCAP reader failed on it)",
            ))
        })
    }

    /// [`Self::open`] on the bytes of `path`.
    pub fn parse(bytes: &[u8], path: &Path, opts: &LogOptions) -> Result<Self> {
        let bad = |problem: String| Error::invalid(path.display().to_string(), problem);
        let largest_chunk = check_chunks(bytes).map_err(bad)?;
        let topics = &topics(bytes, path, opts)?;
        let info_topic = topics.camera_info_topic();
        let pose_topic = match &topics.poses {
            BagPoses::Topic(t) => Some(t.as_str()),
            BagPoses::Tf { .. } => None,
        };
        let mut images: Vec<Image> = Vec::new();
        let mut infos: Vec<CameraInfo> = Vec::new();
        let mut poses: Vec<(f64, DMat4)> = Vec::new();
        // child frame → (parent frame, links in time; static links have stamp NaN).
        let mut tree: HashMap<String, (String, Vec<Link>)> = HashMap::new();
        // No record is longer than the file or, inside a chunk, than the
        // chunk's declared (and already bounded) uncompressed size.
        let record_limit = largest_chunk.max(bytes.len() as u64) as usize;
        for (n, message) in messages(bytes, record_limit).enumerate() {
            let m = message.map_err(|e| bad(format!("record {n}: {e}")))?;
            let topic = m.channel.topic.as_str();
            let wanted = if topic == topics.depth {
                Some(IMAGE)
            } else if topic == info_topic {
                Some(CAMERA_INFO)
            } else if topic == "/tf" || topic == "/tf_static" {
                matches!(topics.poses, BagPoses::Tf { .. }).then_some(TF_MESSAGE)
            } else if Some(topic) == pose_topic {
                Some(POSE_STAMPED)
            } else {
                None
            };
            let Some(schema) = wanted else { continue };
            let found = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            if found != schema || m.channel.message_encoding != "cdr" {
                return Err(bad(format!(
                    "topic {topic}: {found:?} in {:?}; expected {schema} in cdr",
                    m.channel.message_encoding
                )));
            }
            let fail = |e: String| bad(format!("topic {topic}, message {n}: {e}"));
            match schema {
                IMAGE => images.push(decode_cdr(&m.data).map_err(fail)?),
                CAMERA_INFO => infos.push(decode_cdr(&m.data).map_err(fail)?),
                POSE_STAMPED => {
                    let p: PoseStamped = decode_cdr(&m.data).map_err(fail)?;
                    let t = transform_matrix(&p.pose).ok_or_else(|| {
                        fail("pose is not finite or its quaternion not unit".into())
                    })?;
                    poses.push((p.header.stamp.seconds(), t));
                }
                _ => {
                    let tf: TfMessage = decode_cdr(&m.data).map_err(fail)?;
                    for t in tf.transforms {
                        let mat = transform_matrix(&t.transform).ok_or_else(|| {
                            fail(format!(
                                "transform {} → {} is not finite or its quaternion not unit",
                                t.header.frame_id, t.child_frame_id
                            ))
                        })?;
                        let stamp = if topic == "/tf_static" {
                            f64::NAN
                        } else {
                            t.header.stamp.seconds()
                        };
                        let entry = tree
                            .entry(t.child_frame_id.clone())
                            .or_insert_with(|| (t.header.frame_id.clone(), Vec::new()));
                        entry.1.push(Link {
                            stamp_s: stamp,
                            parent_from_child: mat,
                        });
                    }
                }
            }
        }
        if images.is_empty() {
            return Err(bad(format!("no {IMAGE} messages on {}", topics.depth)));
        }
        poses.sort_by(|a, b| a.0.total_cmp(&b.0));
        infos.sort_by(|a, b| {
            a.header
                .stamp
                .seconds()
                .total_cmp(&b.header.stamp.seconds())
        });
        images.sort_by(|a, b| {
            a.header
                .stamp
                .seconds()
                .total_cmp(&b.header.stamp.seconds())
        });
        let tol = opts.max_time_diff_s;
        let mut frames = Vec::new();
        let mut unmatched = 0;
        for image in images {
            let t = image.header.stamp.seconds();
            let pose = match &topics.poses {
                BagPoses::Topic(_) => nearest(&poses, t, tol),
                BagPoses::Tf { world_frame } => {
                    chain(&tree, world_frame, &image.header.frame_id, t, tol)
                }
            };
            let Some(log_pose) = pose else {
                unmatched += 1;
                continue;
            };
            let what = format!("{} pose of the image at {t:.4} s", path.display());
            let world_from_camera = opts.world_from_camera(log_pose.as_mat4(), &what)?;
            let intrinsics = match opts.pinhole {
                Some(p) => p.intrinsics(image.width, image.height, opts.max_depth_m)?,
                None => {
                    let info = infos
                        .iter()
                        .rev()
                        .find(|i| i.header.stamp.seconds() <= t)
                        .or(infos.first())
                        .ok_or_else(|| {
                            bad(format!(
                                "no {CAMERA_INFO} on {info_topic}; name it with --camera-info-topic or give --intrinsics"
                            ))
                        })?;
                    Pinhole {
                        fx: info.k[0] as f32,
                        fy: info.k[4] as f32,
                        cx: info.k[2] as f32,
                        cy: info.k[5] as f32,
                    }
                    .intrinsics(image.width, image.height, opts.max_depth_m)?
                }
            };
            frames.push(BagFrame {
                stamp_s: t,
                image,
                world_from_camera,
                intrinsics,
            });
        }
        if frames.is_empty() {
            return Err(bad(format!(
                "none of the {unmatched} depth images on {} has a pose within {tol} s ({}); \
                 check the frame names or raise --max-time-diff",
                topics.depth,
                match &topics.poses {
                    BagPoses::Tf { world_frame } => format!("/tf from {world_frame}"),
                    BagPoses::Topic(t) => format!("poses on {t}"),
                }
            )));
        }
        Ok(Self {
            path: path.to_path_buf(),
            depth_topic: topics.depth.clone(),
            frames,
            unmatched,
        })
    }
}

/// Largest decompressed chunk accepted, bytes. rosbag2 writes chunks of
/// about 1 MiB (one large image makes a bigger one; its cache holds at most
/// 100 MiB by default); the `mcap` reader allocates a chunk's or a record's
/// declared size before decompressing it, so a corrupt size would abort the
/// process on allocation instead of failing.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// The bag's messages in file order, each record's declared length bounded
/// by `record_limit` bytes. `mcap::MessageStream` bounds no record inside a
/// chunk and reserves a corrupt length (fuzz_mcap found 6.7e17 bytes) before
/// reading it, which aborts; and it parses every record, where a short
/// attachment record panics (`parse_record` slices past its end). This
/// reader drives the crate's sans-io reader with the bound and parses only
/// schemas, channels and messages.
fn messages(bytes: &[u8], record_limit: usize) -> BagMessages<'_> {
    BagMessages {
        reader: mcap::sans_io::LinearReader::new_with_options(
            mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(record_limit),
        ),
        rest: bytes,
        channels: mcap::read::ChannelAccumulator::default(),
        past_data_end: false,
        done: false,
    }
}

/// Answers a sans-io reader's request for `need` bytes from the front of
/// `rest` (none left: end of file).
fn feed(reader: &mut mcap::sans_io::LinearReader, rest: &mut &[u8], need: usize) {
    let n = need.min(rest.len());
    reader.insert(n).copy_from_slice(&rest[..n]);
    reader.notify_read(n);
    *rest = &rest[n..];
}

struct BagMessages<'a> {
    reader: mcap::sans_io::LinearReader,
    /// The bytes not yet handed to the reader.
    rest: &'a [u8],
    channels: mcap::read::ChannelAccumulator<'static>,
    /// After the data end record come the summary's copies, not read.
    past_data_end: bool,
    /// Nothing follows an error.
    done: bool,
}

impl Iterator for BagMessages<'_> {
    type Item = mcap::McapResult<mcap::Message<'static>>;

    fn next(&mut self) -> Option<Self::Item> {
        use mcap::records::{Record, op};
        use mcap::sans_io::LinearReadEvent;
        if self.done {
            return None;
        }
        loop {
            let record = match self.reader.next_event()? {
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    feed(&mut self.reader, &mut self.rest, need);
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    if opcode == op::DATA_END {
                        self.past_data_end = true;
                    }
                    if self.past_data_end
                        || !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE)
                    {
                        continue;
                    }
                    mcap::parse_record(opcode, data).map(Record::into_owned)
                }
            };
            let linked = match record {
                Ok(Record::Schema { header, data }) => self.channels.add_schema(header, data),
                Ok(Record::Channel(channel)) => self.channels.add_channel(channel),
                Ok(Record::Message { header, data }) => {
                    match self.channels.get(header.channel_id) {
                        Some(channel) => {
                            return Some(Ok(mcap::Message {
                                channel,
                                sequence: header.sequence,
                                log_time: header.log_time,
                                publish_time: header.publish_time,
                                data,
                            }));
                        }
                        None => Err(mcap::McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        )),
                    }
                }
                Ok(_) => Ok(()),
                Err(e) => Err(e),
            };
            if let Err(e) = linked {
                self.done = true;
                return Some(Err(e));
            }
        }
    }
}

/// Walks the bag's records without decompressing and refuses chunks whose
/// declared size is implausible or whose compression is not supported.
/// Returns the largest declared uncompressed chunk size, bytes.
fn check_chunks(bytes: &[u8]) -> std::result::Result<u64, String> {
    use mcap::records::{Record, op};
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(bytes.len())
            .with_emit_chunks(true),
    );
    let mut rest = bytes;
    let mut largest = 0;
    let mut n = 0usize;
    while let Some(event) = reader.next_event() {
        let record = match event.map_err(|e| format!("record {n}: {e}"))? {
            LinearReadEvent::ReadRequest(need) => {
                feed(&mut reader, &mut rest, need);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => {
                n += 1;
                if opcode != op::CHUNK {
                    continue;
                }
                mcap::parse_record(opcode, data).map_err(|e| format!("record {n}: {e}"))?
            }
        };
        if let Record::Chunk { header, .. } = record {
            if header.uncompressed_size > MAX_CHUNK_BYTES {
                return Err(format!(
                    "record {n}: a chunk declares {} bytes uncompressed (at most {MAX_CHUNK_BYTES} accepted): corrupt bag",
                    header.uncompressed_size
                ));
            }
            if !matches!(header.compression.as_str(), "" | "zstd") {
                return Err(format!(
                    "record {n}: chunk compression {:?}; supported: none and zstd (`ros2 bag convert` rewrites a bag)",
                    header.compression
                ));
            }
            largest = largest.max(header.uncompressed_size);
        }
    }
    Ok(largest)
}

/// The pose nearest in time to `t` within `tol` (`poses` sorted).
fn nearest(poses: &[(f64, DMat4)], t: f64, tol: f64) -> Option<DMat4> {
    let i = poses.partition_point(|p| p.0 < t);
    [i.checked_sub(1), (i < poses.len()).then_some(i)]
        .into_iter()
        .flatten()
        .map(|k| poses[k])
        .filter(|p| (p.0 - t).abs() <= tol)
        .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
        .map(|p| p.1)
}

/// `world_from_frame` through the tf tree at time `t`: every dynamic link at
/// its nearest stamp within `tol`, static links at any time.
fn chain(
    tree: &HashMap<String, (String, Vec<Link>)>,
    world: &str,
    frame: &str,
    t: f64,
    tol: f64,
) -> Option<DMat4> {
    let mut m = DMat4::IDENTITY;
    let mut current = frame.to_string();
    for _ in 0..64 {
        if current == world {
            return Some(m);
        }
        let (parent, links) = tree.get(&current)?;
        let link = links
            .iter()
            .filter(|l| l.stamp_s.is_nan() || (l.stamp_s - t).abs() <= tol)
            .min_by(|a, b| {
                let d = |l: &Link| {
                    if l.stamp_s.is_nan() {
                        0.0
                    } else {
                        (l.stamp_s - t).abs()
                    }
                };
                d(a).total_cmp(&d(b))
            })?;
        m = link.parent_from_child * m;
        current = parent.clone();
    }
    None
}

impl FrameSource for BagLog {
    fn describe(&self) -> String {
        format!("ROS 2 bag {} ({})", self.path.display(), self.depth_topic)
    }

    fn len(&self) -> usize {
        self.frames.len()
    }

    fn frame_file(&self, i: usize) -> PathBuf {
        // One file holds every frame: name the frame by its stamp.
        PathBuf::from(format!(
            "{}#{:.9}",
            self.path.display(),
            self.frames[i].stamp_s
        ))
    }

    fn frame(&self, i: usize) -> Result<LogFrame> {
        let f = &self.frames[i];
        let img = &f.image;
        let what = format!(
            "{} {} image at {:.4} s",
            self.path.display(),
            self.depth_topic,
            f.stamp_s
        );
        let bad = |problem: String| Error::invalid(what.clone(), problem);
        let (w, h) = (img.width as usize, img.height as usize);
        let bytes_per = match img.encoding.as_str() {
            "16UC1" | "mono16" => 2,
            "32FC1" => 4,
            other => {
                return Err(bad(format!(
                    "encoding {other:?}; expected 16UC1 (millimetres) or 32FC1 (metres)"
                )));
            }
        };
        let step = img.step as usize;
        if step < w * bytes_per || img.data.len() < step * h.saturating_sub(1) + w * bytes_per {
            return Err(bad(format!(
                "{} bytes of data for {w}x{h} {} with step {step}",
                img.data.len(),
                img.encoding
            )));
        }
        let big = img.is_bigendian != 0;
        let max = f.intrinsics.max_depth_m;
        let mut depth_m = Vec::with_capacity(w * h);
        for v in 0..h {
            let row = &img.data[v * step..v * step + w * bytes_per];
            for px in row.chunks_exact(bytes_per) {
                let z = if bytes_per == 2 {
                    let raw = if big {
                        u16::from_be_bytes([px[0], px[1]])
                    } else {
                        u16::from_le_bytes([px[0], px[1]])
                    };
                    raw as f32 * 1e-3
                } else {
                    let b = [px[0], px[1], px[2], px[3]];
                    let z = if big {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if z.is_finite() { z } else { 0.0 }
                };
                depth_m.push(if z > 0.0 && z <= max { z } else { 0.0 });
            }
        }
        Ok(LogFrame {
            timestamp_s: f.stamp_s,
            file: what,
            data: FrameData::Depth(DepthImage {
                depth_m,
                intrinsics: f.intrinsics,
                world_from_camera: f.world_from_camera,
            }),
        })
    }
}
