//! `scage render`: depth frames, colour maps and world points.

use std::path::PathBuf;

use glam::Mat4;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::export;
use crate::gpu::GpuContext;
use crate::scene::Scene;
use crate::scene::bvh::FlatBvh;
use crate::sensor::back_project::{BackProjector, valid_points};
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sensor::depth::DepthImage;
use crate::sim::noise::{DepthNoise, apply_depth_noise};
use crate::sim::render::DepthRenderer;
use crate::sim::render_cpu::render_depth_cpu;

/// Which implementation renders depth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
pub enum RenderDevice {
    /// WGSL kernels on the GPU context's adapter.
    Gpu,
    /// The CPU twins (reference implementation).
    Cpu,
}

/// Options of `scage render`.
#[derive(Clone, Debug)]
pub struct RenderJob {
    pub poses: Vec<Pose>,
    pub intrinsics: Intrinsics,
    /// Apply the noisy-depth model with this seed.
    pub noise: Option<(DepthNoise, u64)>,
    pub device: RenderDevice,
    pub out_dir: PathBuf,
}

/// One written frame in `frames.json`.
#[derive(Debug, Serialize)]
pub struct FrameRecord {
    pub index: usize,
    pub pose: Pose,
    /// Column-major 4×4 camera → world (x right, y down, z forward).
    pub world_from_camera: [f32; 16],
    pub valid_fraction: f32,
    pub points: usize,
    pub depth_mm_png: String,
    pub depth_color_png: String,
    pub points_ply: String,
}

/// Summary of a render job, also written as `frames.json` in the output folder.
#[derive(Debug, Serialize)]
pub struct RenderSummary {
    pub scene: String,
    pub device: RenderDevice,
    pub adapter: Option<String>,
    pub intrinsics: Intrinsics,
    pub noise: Option<DepthNoise>,
    pub frames: Vec<FrameRecord>,
}

/// Renders depth for each pose, back-projects it, and writes per frame:
/// `frame_NNN_depth_mm.png` (16-bit mm), `frame_NNN_depth.png` (colour map),
/// `frame_NNN_points.ply` (world-frame points), plus `frames.json`.
pub fn render(ctx: Option<&GpuContext>, scene: &Scene, job: &RenderJob) -> Result<RenderSummary> {
    let poses = if job.poses.is_empty() {
        if scene.start_poses.is_empty() {
            vec![scene.default_pose()]
        } else {
            scene.start_poses.clone()
        }
    } else {
        job.poses.clone()
    };
    for (i, p) in poses.iter().enumerate() {
        p.validate(&format!("pose {i}"))?;
    }
    let matrices: Vec<Mat4> = poses.iter().map(|p| p.world_from_camera()).collect();
    let bvh = FlatBvh::build(&scene.mesh)?;
    let (mut frames, points) = match (job.device, ctx) {
        (RenderDevice::Gpu, Some(ctx)) => {
            let frames = DepthRenderer::new(ctx, &bvh)?.render(ctx, &job.intrinsics, &matrices)?;
            let frames = add_noise(frames, job.noise)?;
            let points = BackProjector::new(ctx)?.run(ctx, &frames, false)?;
            (frames, points)
        }
        (RenderDevice::Gpu, None) => {
            return Err(Error::invalid(
                "--device",
                "gpu rendering needs a GPU context",
            ));
        }
        (RenderDevice::Cpu, _) => {
            let frames = add_noise(
                render_depth_cpu(&bvh, &job.intrinsics, &matrices)?,
                job.noise,
            )?;
            let points = crate::sensor::back_project::back_project_cpu(&frames, false)?;
            (frames, points)
        }
    };
    let n_pix = job.intrinsics.pixel_count();
    let mut records = Vec::new();
    for (i, frame) in frames.iter_mut().enumerate() {
        let stem = format!("frame_{i:03}");
        let mm = format!("{stem}_depth_mm.png");
        let color = format!("{stem}_depth.png");
        let ply = format!("{stem}_points.ply");
        export::depth_png::write_depth_mm_png(&job.out_dir.join(&mm), frame)?;
        export::depth_png::write_depth_color_png(&job.out_dir.join(&color), frame)?;
        let pts = valid_points(&points[i * n_pix..(i + 1) * n_pix]);
        export::ply::write_points_ply(&job.out_dir.join(&ply), &pts, None)?;
        records.push(FrameRecord {
            index: i,
            pose: poses[i],
            world_from_camera: frame.world_from_camera.to_cols_array(),
            valid_fraction: frame.valid_fraction(),
            points: pts.len(),
            depth_mm_png: mm,
            depth_color_png: color,
            points_ply: ply,
        });
    }
    let summary = RenderSummary {
        scene: scene.name.clone(),
        device: job.device,
        adapter: ctx.map(|c| c.describe()),
        intrinsics: job.intrinsics,
        noise: job.noise.map(|(n, _)| n),
        frames: records,
    };
    let json = serde_json::to_vec_pretty(&summary).expect("summary serialises");
    export::write_atomic(&job.out_dir.join("frames.json"), &json)?;
    Ok(summary)
}

pub fn add_noise(
    frames: Vec<DepthImage>,
    noise: Option<(DepthNoise, u64)>,
) -> Result<Vec<DepthImage>> {
    match noise {
        None => Ok(frames),
        Some((n, seed)) => frames
            .iter()
            .enumerate()
            .map(|(i, f)| apply_depth_noise(f, &n, seed, i as u64))
            .collect(),
    }
}
