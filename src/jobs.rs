//! What the CLI commands do, as library calls (the CLI only parses flags).
//! Each job returns a serialisable summary that the CLI prints as JSON.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Mat4;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::export;
use crate::gpu::GpuContext;
use crate::scene::Scene;
use crate::scene::bvh::FlatBvh;
use crate::sensor::back_project::{BackProjector, valid_points};
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sensor::depth::{DepthImage, DepthRenderer};
use crate::sensor::depth_cpu::render_depth_cpu;
use crate::sensor::noise::{DepthNoise, apply_depth_noise};

/// Summary of a scene, as printed by `scage scene info`.
#[derive(Debug, Serialize)]
pub struct SceneInfo {
    pub name: String,
    pub vertices: usize,
    pub triangles: usize,
    pub degenerate_removed: usize,
    pub bounds_min_m: [f32; 3],
    pub bounds_max_m: [f32; 3],
    pub explore_bounds_min_m: [f32; 3],
    pub explore_bounds_max_m: [f32; 3],
    pub surface_area_m2: f64,
    pub step_budget: u32,
    pub start_poses: Vec<Pose>,
    pub rooms: Option<Vec<crate::scene::procedural::Room>>,
}

pub fn scene_info(scene: &Scene) -> SceneInfo {
    SceneInfo {
        name: scene.name.clone(),
        vertices: scene.stats.vertices,
        triangles: scene.stats.triangles,
        degenerate_removed: scene.stats.degenerate_removed,
        bounds_min_m: scene.stats.bounds.min.to_array(),
        bounds_max_m: scene.stats.bounds.max.to_array(),
        explore_bounds_min_m: scene.explore_bounds.min.to_array(),
        explore_bounds_max_m: scene.explore_bounds.max.to_array(),
        surface_area_m2: scene.stats.surface_area_m2,
        step_budget: scene.step_budget,
        start_poses: scene.start_poses.clone(),
        rooms: scene.procedural.as_ref().map(|a| a.rooms.clone()),
    }
}

/// Writes the scene mesh as `.ply` or `.glb` (chosen by the extension).
pub fn scene_export(scene: &Scene, out: &Path) -> Result<()> {
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("ply") => export::ply::write_mesh_ply(out, &scene.mesh),
        Some("glb") => export::glb::write_mesh_glb(out, &scene.mesh),
        _ => Err(Error::invalid(
            "--out",
            format!("{}: expected a .ply or .glb file name", out.display()),
        )),
    }
}

/// Which implementation renders depth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
pub enum Device {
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
    pub device: Device,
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
    pub device: Device,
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
        (Device::Gpu, Some(ctx)) => {
            let frames = DepthRenderer::new(ctx, &bvh)?.render(ctx, &job.intrinsics, &matrices)?;
            let frames = add_noise(frames, job.noise)?;
            let points = BackProjector::new(ctx)?.run(ctx, &frames, false)?;
            (frames, points)
        }
        (Device::Gpu, None) => {
            return Err(Error::invalid(
                "--device",
                "gpu rendering needs a GPU context",
            ));
        }
        (Device::Cpu, _) => {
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

fn add_noise(frames: Vec<DepthImage>, noise: Option<(DepthNoise, u64)>) -> Result<Vec<DepthImage>> {
    match noise {
        None => Ok(frames),
        Some((n, seed)) => frames
            .iter()
            .enumerate()
            .map(|(i, f)| apply_depth_noise(f, &n, seed, i as u64))
            .collect(),
    }
}

/// Poses for profiling: `n` yaw steps around each start pose (or the default pose).
pub fn profile_poses(scene: &Scene, n: usize) -> Vec<Mat4> {
    let bases = if scene.start_poses.is_empty() {
        vec![scene.default_pose()]
    } else {
        scene.start_poses.clone()
    };
    (0..n)
        .map(|k| {
            let b = bases[k % bases.len()];
            let yaw = b.yaw_rad + std::f32::consts::TAU * k as f32 / n as f32;
            Pose::new(b.position, yaw, 0.0).world_from_camera()
        })
        .collect()
}

/// Side-by-side throughput of the GPU depth kernel and its CPU twin.
#[derive(Debug, Serialize)]
pub struct RenderProfile {
    pub scene: String,
    pub adapter: String,
    pub triangles: usize,
    pub bvh_nodes: usize,
    pub bvh_depth: usize,
    pub width: u32,
    pub height: u32,
    pub poses: usize,
    pub gpu_repeats: usize,
    pub gpu_ms_per_frame: f64,
    pub gpu_mrays_per_s: f64,
    pub cpu_threads: usize,
    pub cpu_ms_per_frame: f64,
    pub cpu_mrays_per_s: f64,
    /// GPU rays/s divided by CPU-twin rays/s, measured in the same run.
    pub gpu_over_cpu: f64,
    /// Fraction of pixels whose GPU and CPU depth differ by more than 1 mm.
    pub mismatch_fraction: f64,
}

/// Renders `poses` poses `repeats` times on the GPU (one batched dispatch
/// each, readback included) and once on the CPU twin, and compares.
pub fn profile_render(
    ctx: &GpuContext,
    scene: &Scene,
    intrinsics: &Intrinsics,
    poses: usize,
    repeats: usize,
) -> Result<RenderProfile> {
    let bvh = FlatBvh::build(&scene.mesh)?;
    let matrices = profile_poses(scene, poses.max(1));
    // CPU twin first: llvmpipe's worker threads may keep spinning briefly after GPU work.
    let t = Instant::now();
    let cpu = render_depth_cpu(&bvh, intrinsics, &matrices)?;
    let cpu_s = t.elapsed().as_secs_f64();
    let renderer = DepthRenderer::new(ctx, &bvh)?;
    let gpu_first = renderer.render_batch(ctx, intrinsics, &matrices)?; // warm-up + comparison
    let bar = crate::jobs::progress(repeats as u64, "GPU render");
    let t = Instant::now();
    for _ in 0..repeats {
        renderer.render_batch(ctx, intrinsics, &matrices)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let gpu_s = t.elapsed().as_secs_f64() / repeats.max(1) as f64;
    let cpu_flat: Vec<f32> = cpu.iter().flat_map(|f| f.depth_m.iter().copied()).collect();
    let mismatches = gpu_first
        .iter()
        .zip(&cpu_flat)
        .filter(|(a, b)| (*a - *b).abs() > 1e-3)
        .count();
    let rays = (intrinsics.pixel_count() * matrices.len()) as f64;
    Ok(RenderProfile {
        scene: scene.name.clone(),
        adapter: ctx.describe(),
        triangles: scene.mesh.triangles.len(),
        bvh_nodes: bvh.nodes.len(),
        bvh_depth: bvh.depth,
        width: intrinsics.width,
        height: intrinsics.height,
        poses: matrices.len(),
        gpu_repeats: repeats,
        gpu_ms_per_frame: 1e3 * gpu_s / matrices.len() as f64,
        gpu_mrays_per_s: rays / gpu_s / 1e6,
        cpu_threads: rayon::current_num_threads(),
        cpu_ms_per_frame: 1e3 * cpu_s / matrices.len() as f64,
        cpu_mrays_per_s: rays / cpu_s / 1e6,
        gpu_over_cpu: cpu_s / gpu_s,
        mismatch_fraction: mismatches as f64 / rays,
    })
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>14} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}
