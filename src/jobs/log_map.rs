//! `scage map --frames`: integrate a real sensor log (no scene, no ground
//! truth) into the GPU map and write the same map outputs as `scage map`,
//! with statistics that need no ground truth.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::Result;
use crate::export::write_atomic;
use crate::geom::Aabb;
use crate::gpu::GpuContext;
use crate::logs::{FrameData, FrameSource};
use crate::map::depth_align::{DepthAlignConfig, estimate_scale, scaled};
use crate::map::export::{
    write_occupied_ply, write_octomap_bt, write_point_store_ply, write_top_down_png,
};
use crate::map::voxel_map::MapStats;
use crate::map::{GpuVoxelMap, MapConfig, MapView};
use crate::sensor::back_project::RAY_HIT;

/// Options of `scage map --frames`.
#[derive(Clone, Debug)]
pub struct LogMapJob {
    pub map: MapConfig,
    /// Integrate every `stride`-th frame (1: all).
    pub stride: usize,
    /// Stop after this many integrated frames (`None`: all).
    pub max_frames: Option<usize>,
    pub out_dir: PathBuf,
    /// Scale each depth frame onto the map before integrating it
    /// (`--align-depth`; [`crate::map::depth_align`]): for monocular depth
    /// estimates. Point clouds are integrated as they are.
    pub depth_align: Option<DepthAlignConfig>,
}

/// What `scage map --frames` writes to `metrics.json`.
#[derive(Debug, Serialize)]
pub struct LogMapSummary {
    /// The log read (`describe()` of its source).
    pub source: String,
    /// Frames integrated.
    pub frames: usize,
    /// Time stamps of the first and last integrated frame, seconds (log clock).
    pub time_span_s: (f64, f64),
    pub free_voxels: usize,
    pub occupied_voxels: usize,
    /// Observed (free + occupied) volume, m³.
    pub observed_volume_m3: f64,
    pub point_store_points: usize,
    /// Per frame: milliseconds to integrate it (upload, GPU back-projection,
    /// ray casting and P̃ update, mirror sync), not counting PNG decoding.
    pub integrate_ms: Vec<f64>,
    /// Per frame: milliseconds to read and decode it.
    pub decode_ms: Vec<f64>,
    /// Camera position of each integrated frame, metres (world, +Z up).
    pub camera_positions_m: Vec<[f32; 3]>,
    /// The bounds of the map's occupied and free voxels, metres (world, +Z up).
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    pub map: MapStats,
    /// With `--align-depth`, per integrated frame: the factor its depths
    /// were multiplied by (`null`: too little of the map in view, or not a
    /// depth frame).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub depth_scales: Vec<Option<f32>>,
}

/// The indices of `source` the job integrates.
pub fn selected(source: &dyn FrameSource, job: &LogMapJob) -> Vec<usize> {
    (0..source.len())
        .step_by(job.stride.max(1))
        .take(job.max_frames.unwrap_or(usize::MAX))
        .collect()
}

/// A map being built from a log frame by frame, with what its summary needs.
pub struct LogMapper {
    pub map: GpuVoxelMap,
    /// Log indices integrated so far, in order (of the listing they were read from).
    pub integrated: Vec<usize>,
    integrate_ms: Vec<f64>,
    decode_ms: Vec<f64>,
    positions: Vec<[f32; 3]>,
    span: (f64, f64),
    depth_align: Option<DepthAlignConfig>,
    depth_scales: Vec<Option<f32>>,
}

impl LogMapper {
    pub fn new(
        ctx: &GpuContext,
        config: MapConfig,
        depth_align: Option<DepthAlignConfig>,
    ) -> Result<Self> {
        if let Some(a) = &depth_align {
            a.validate()?;
        }
        Ok(Self {
            map: GpuVoxelMap::new(ctx, config)?,
            depth_align,
            depth_scales: Vec::new(),
            integrated: Vec::new(),
            integrate_ms: Vec::new(),
            decode_ms: Vec::new(),
            positions: Vec::new(),
            span: (f64::INFINITY, f64::NEG_INFINITY),
        })
    }

    /// Reads frame `i` of `source` and integrates it.
    pub fn add(&mut self, ctx: &GpuContext, source: &dyn FrameSource, i: usize) -> Result<()> {
        let t0 = Instant::now();
        let frame = source.frame(i)?;
        let decoded = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let aligned;
        let data = match (&frame.data, &self.depth_align) {
            (FrameData::Depth(d), Some(cfg)) => {
                let est = estimate_scale(d, &self.map.mirror, cfg)?;
                self.depth_scales.push(est.aligned.then_some(est.scale));
                if est.aligned {
                    aligned = FrameData::Depth(scaled(d, &est));
                    &aligned
                } else {
                    &frame.data
                }
            }
            (_, Some(_)) => {
                self.depth_scales.push(None);
                &frame.data
            }
            (_, None) => &frame.data,
        };
        integrate(ctx, &mut self.map, data)?;
        self.integrate_ms.push(t1.elapsed().as_secs_f64() * 1e3);
        self.decode_ms.push(decoded);
        self.span = (
            self.span.0.min(frame.timestamp_s),
            self.span.1.max(frame.timestamp_s),
        );
        self.positions
            .push(frame.world_from_sensor().w_axis.truncate().to_array());
        self.integrated.push(i);
        Ok(())
    }

    /// Writes `occupied.ply`, `points.ply`, `map.bt`, `topdown.png` and
    /// `metrics.json` (each atomically) into `out_dir` and returns the summary.
    pub fn write_outputs(&self, source: &str, out_dir: &Path) -> Result<LogMapSummary> {
        let map = &self.map.mirror;
        let bounds = observed_bounds(map);
        write_occupied_ply(&out_dir.join("occupied.ply"), map)?;
        write_point_store_ply(&out_dir.join("points.ply"), map, None)?;
        write_octomap_bt(&out_dir.join("map.bt"), map)?;
        if let Some(b) = bounds {
            write_top_down_png(&out_dir.join("topdown.png"), map, &b, (b.min.z, b.max.z), 3)?;
        }
        let (free, occ) = map.counts();
        let voxel_m3 = (map.voxel_size() as f64).powi(3);
        let b = bounds.unwrap_or(Aabb::new(glam::Vec3::ZERO, glam::Vec3::ZERO));
        let summary = LogMapSummary {
            source: source.to_string(),
            frames: self.integrated.len(),
            time_span_s: self.span,
            free_voxels: free,
            occupied_voxels: occ,
            observed_volume_m3: (free + occ) as f64 * voxel_m3,
            point_store_points: map.point_count(),
            integrate_ms: self.integrate_ms.clone(),
            decode_ms: self.decode_ms.clone(),
            camera_positions_m: self.positions.clone(),
            bounds_min: b.min.to_array(),
            bounds_max: b.max.to_array(),
            map: self.map.stats(),
            depth_scales: self.depth_scales.clone(),
        };
        write_atomic(
            &out_dir.join("metrics.json"),
            &serde_json::to_vec_pretty(&summary).expect("serialisable"),
        )?;
        Ok(summary)
    }
}

/// Integrates the frames of `source` into a fresh GPU map (returned, for
/// callers that go on to score or plan on it) and writes `occupied.ply`,
/// `points.ply`, `map.bt`, `topdown.png` and `metrics.json` into `out_dir`.
pub fn map_log(
    ctx: &GpuContext,
    source: &dyn FrameSource,
    job: &LogMapJob,
) -> Result<(GpuVoxelMap, LogMapSummary)> {
    let mut mapper = LogMapper::new(ctx, job.map, job.depth_align)?;
    let indices = selected(source, job);
    let bar = crate::progress::progress(indices.len() as u64, "integrating");
    for &i in &indices {
        mapper.add(ctx, source, i)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = mapper.write_outputs(&source.describe(), &job.out_dir)?;
    Ok((mapper.map, summary))
}

/// How `scage map --frames --follow` waits for frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FollowOptions {
    /// Seconds between looks at the folder.
    pub poll_s: f64,
    /// Stop after this many seconds without a new frame (`None`: never;
    /// stop with Ctrl-C, the outputs on disk are always complete).
    pub idle_s: Option<f64>,
}

/// Follows a log that another process is still writing: every `poll_s`
/// seconds `open()` lists it again; frames past those integrated (in the
/// job's stride) are integrated in order and the outputs rewritten
/// atomically, so a reader never sees a half-written map. A frame that
/// does not open yet (its pose or file not written completely) is retried
/// at the next look; if it still fails when the idle time runs out, that
/// error is returned. Returns the summary of the last outputs written.
pub fn follow_log(
    ctx: &GpuContext,
    open: &dyn Fn() -> Result<Box<dyn FrameSource>>,
    job: &LogMapJob,
    follow: &FollowOptions,
    on_update: &mut dyn FnMut(&LogMapSummary),
) -> Result<LogMapSummary> {
    let mut mapper = LogMapper::new(ctx, job.map, job.depth_align)?;
    let mut last_new = Instant::now();
    let mut last_summary: Option<LogMapSummary> = None;
    let stride = job.stride.max(1);
    let limit = job.max_frames.unwrap_or(usize::MAX);
    // Frames already taken or skipped by the stride, by file: a log listed
    // again may gain frames anywhere in time order (a pose written late).
    let mut seen: std::collections::HashSet<PathBuf> = Default::default();
    loop {
        let mut pending: Option<crate::error::Error> = None;
        let mut added = 0;
        match open() {
            Ok(source) => {
                for i in 0..source.len() {
                    if mapper.integrated.len() >= limit {
                        break;
                    }
                    let file = source.frame_file(i);
                    if seen.contains(&file) {
                        continue;
                    }
                    if !seen.len().is_multiple_of(stride) {
                        seen.insert(file);
                        continue;
                    }
                    if let Err(e) = mapper.add(ctx, source.as_ref(), i) {
                        pending = Some(e);
                        break;
                    }
                    seen.insert(file);
                    added += 1;
                }
                if added > 0 {
                    let s = mapper.write_outputs(&source.describe(), &job.out_dir)?;
                    on_update(&s);
                    last_summary = Some(s);
                    last_new = Instant::now();
                }
            }
            Err(e) => pending = Some(e),
        }
        let idle = last_new.elapsed().as_secs_f64();
        let done = mapper.integrated.len() >= limit
            || follow
                .idle_s
                .is_some_and(|limit_s| idle >= limit_s && added == 0);
        if done {
            return match (last_summary, pending) {
                (_, Some(e)) if mapper.integrated.len() < limit => Err(e),
                (Some(s), _) => Ok(s),
                (None, _) => Err(crate::error::Error::invalid(
                    "--follow",
                    format!("no frame arrived within {idle:.1} s"),
                )),
            };
        }
        std::thread::sleep(std::time::Duration::from_secs_f64(follow.poll_s.max(0.01)));
    }
}

/// Integrates one frame: a depth image (its 0 means "no measurement" and
/// carves nothing), or a point cloud as returns seen from its sensor.
pub fn integrate(ctx: &GpuContext, map: &mut GpuVoxelMap, data: &FrameData) -> Result<()> {
    match data {
        FrameData::Depth(d) => map.integrate_frames(ctx, std::slice::from_ref(d), false),
        FrameData::Points {
            world_from_sensor,
            points,
            ..
        } => {
            let origin = world_from_sensor.w_axis.truncate();
            let ends: Vec<glam::Vec4> = points.iter().map(|p| p.extend(RAY_HIT)).collect();
            map.integrate_ray_ends(ctx, &ends, &[origin])
        }
    }
}

/// The box of every observed voxel, metres (`None` for an empty map).
pub fn observed_bounds(map: &dyn MapView) -> Option<Aabb> {
    let s = map.voxel_size();
    let mut b: Option<Aabb> = None;
    map.visit_observed((i32::MIN, i32::MAX), &mut |v, _| {
        let lo = v.as_vec3() * s;
        let hi = lo + s;
        match &mut b {
            Some(b) => {
                b.grow(lo);
                b.grow(hi);
            }
            None => b = Some(Aabb::new(lo, hi)),
        }
    });
    b
}
