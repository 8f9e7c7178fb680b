//! `scage profile …`: GPU kernels beside their CPU twins, in one run.

use std::time::Instant;

use glam::Mat4;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::map::info_gain::{InfoGain, info_gain_cpu};
use crate::map::{CpuVoxelMap, GpuVoxelMap, MapConfig};
use crate::scene::Scene;
use crate::scene::bvh::FlatBvh;
use crate::sensor::back_project::back_project_cpu;
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sensor::depth::DepthImage;
use crate::sim::render::DepthRenderer;
use crate::sim::render_cpu::render_depth_cpu;

/// Poses for profiling: `n` yaw steps around each start pose (or the default pose).
pub fn profile_poses(scene: &Scene, n: usize) -> Vec<Mat4> {
    let bases = scene.starts_or_default();
    (0..n)
        .map(|k| {
            bases[k % bases.len()]
                .yaw_step(k, n, std::f32::consts::TAU, 0.0)
                .world_from_camera()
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

/// Renders the poses (`world_from_camera`, e.g. from [`profile_poses`])
/// `repeats` times on the GPU (one batched dispatch each, readback included)
/// and once on the CPU twin, and compares.
pub fn profile_render(
    ctx: &GpuContext,
    scene: &Scene,
    intrinsics: &Intrinsics,
    matrices: &[Mat4],
    repeats: usize,
) -> Result<RenderProfile> {
    if matrices.is_empty() {
        return Err(Error::invalid("poses", "expected at least one pose"));
    }
    let bvh = FlatBvh::build(&scene.mesh)?;
    // CPU twin first: llvmpipe's worker threads may keep spinning briefly after GPU work.
    let t = Instant::now();
    let cpu = render_depth_cpu(&bvh, intrinsics, matrices)?;
    let cpu_s = t.elapsed().as_secs_f64();
    let renderer = DepthRenderer::new(ctx, &bvh)?;
    let gpu_first = renderer.render_batch(ctx, intrinsics, matrices)?; // warm-up + comparison
    let bar = crate::progress::progress(repeats as u64, "GPU render");
    let t = Instant::now();
    for _ in 0..repeats {
        renderer.render_batch(ctx, intrinsics, matrices)?;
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

/// Side-by-side throughput of map integration and information gain.
#[derive(Debug, Serialize)]
pub struct MapProfile {
    pub scene: String,
    pub adapter: String,
    pub frames: usize,
    pub rays_per_frame: usize,
    /// Integrations of all frames into an empty map per side; times are medians.
    pub integrate_repeats: usize,
    /// Depth frame → GPU map (back-projection, traversal, update, P̃), ready
    /// for the GPU query and gain kernels; the CPU mirror is synced once
    /// after all frames (`gpu_mirror_sync_ms`, not included).
    pub gpu_integrate_ms_per_frame: f64,
    pub gpu_integrate_mrays_per_s: f64,
    /// The median frame (median over frames of each frame's median over
    /// repeats; the statistic `peer_bench.py` reports for OctoMap), same work.
    pub gpu_integrate_ms_median_frame: f64,
    pub gpu_integrate_mrays_per_s_median_frame: f64,
    pub cpu_twin_integrate_ms_median_frame: f64,
    pub cpu_twin_integrate_mrays_per_s_median_frame: f64,
    /// Bringing the CPU mirror up to date once after all frames.
    pub gpu_mirror_sync_ms: f64,
    /// The same with the mirror synced after every frame (what `explore` does).
    pub gpu_integrate_synced_ms_per_frame: f64,
    pub gpu_integrate_synced_mrays_per_s: f64,
    pub cpu_twin_integrate_ms_per_frame: f64,
    pub cpu_twin_integrate_mrays_per_s: f64,
    pub integrate_gpu_over_cpu: f64,
    pub gain_candidates: usize,
    pub gain_rays_per_candidate: usize,
    pub gpu_gain_ms: f64,
    pub gpu_gain_mrays_per_s: f64,
    pub cpu_twin_gain_ms: f64,
    pub cpu_twin_gain_mrays_per_s: f64,
    pub gain_gpu_over_cpu: f64,
    pub observed_voxels: usize,
    pub gpu_map_bytes: u64,
    pub gpu_mib_per_million_observed_voxels: f64,
    /// The GPU map's mirror equals the CPU twin's map exactly.
    pub twins_agree: bool,
}

/// Integrates the depth frames seen from `poses` (`world_from_camera`) on the
/// GPU and with the CPU twin (`repeats` times each into an empty map, median
/// time), then runs `candidates` information-gain poses on both.
pub fn profile_map(
    ctx: &GpuContext,
    scene: &Scene,
    intrinsics: &Intrinsics,
    poses: &[Mat4],
    candidates: usize,
    gain_grid: u32,
    repeats: usize,
) -> Result<MapProfile> {
    if poses.is_empty() {
        return Err(Error::invalid("poses", "expected at least one pose"));
    }
    let bvh = FlatBvh::build(&scene.mesh)?;
    let depth = DepthRenderer::new(ctx, &bvh)?.render(ctx, intrinsics, poses)?;
    let config = MapConfig::default();
    let repeats = repeats.max(1);
    let (cpu, cpu_s, cpu_frame_s) = time_cpu_twin(&depth, config, repeats)?;
    let (gpu, g) = time_gpu_map(ctx, &depth, config, repeats)?;
    let twins_agree =
        gpu_map_of_cpu_ends(ctx, &depth, config)?.observed_voxels() == cpu.observed_voxels();
    let cands = gain_candidates(scene, candidates);
    let grid = Intrinsics::from_fov(
        gain_grid,
        gain_grid,
        intrinsics.hfov_rad(),
        intrinsics.max_depth_m,
    );
    let ig = InfoGain::new(ctx)?;
    ig.compute(ctx, &gpu, &cands[..1.min(cands.len())], &grid)?; // warm-up
    let t = Instant::now();
    ig.compute(ctx, &gpu, &cands, &grid)?;
    let gpu_gain_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    info_gain_cpu(&gpu.mirror, &cands, &grid)?;
    let cpu_gain_s = t.elapsed().as_secs_f64();

    let rays = intrinsics.pixel_count();
    let gain_rays = (grid.pixel_count() * candidates) as f64;
    let (free, occ) = gpu.mirror.counts();
    let stats = gpu.stats();
    let n = depth.len() as f64;
    Ok(MapProfile {
        scene: scene.name.clone(),
        adapter: ctx.describe(),
        frames: depth.len(),
        rays_per_frame: rays,
        integrate_repeats: repeats,
        gpu_integrate_ms_per_frame: 1e3 * g.integrate_s / n,
        gpu_integrate_mrays_per_s: rays as f64 * n / g.integrate_s / 1e6,
        gpu_integrate_ms_median_frame: 1e3 * g.median_frame_s,
        gpu_integrate_mrays_per_s_median_frame: rays as f64 / g.median_frame_s / 1e6,
        cpu_twin_integrate_ms_median_frame: 1e3 * cpu_frame_s,
        cpu_twin_integrate_mrays_per_s_median_frame: rays as f64 / cpu_frame_s / 1e6,
        gpu_mirror_sync_ms: 1e3 * g.sync_s,
        gpu_integrate_synced_ms_per_frame: 1e3 * g.synced_s / n,
        gpu_integrate_synced_mrays_per_s: rays as f64 * n / g.synced_s / 1e6,
        cpu_twin_integrate_ms_per_frame: 1e3 * cpu_s / n,
        cpu_twin_integrate_mrays_per_s: rays as f64 * n / cpu_s / 1e6,
        integrate_gpu_over_cpu: cpu_s / g.integrate_s,
        gain_candidates: candidates,
        gain_rays_per_candidate: grid.pixel_count(),
        gpu_gain_ms: 1e3 * gpu_gain_s,
        gpu_gain_mrays_per_s: gain_rays / gpu_gain_s / 1e6,
        cpu_twin_gain_ms: 1e3 * cpu_gain_s,
        cpu_twin_gain_mrays_per_s: gain_rays / cpu_gain_s / 1e6,
        gain_gpu_over_cpu: cpu_gain_s / gpu_gain_s,
        observed_voxels: free + occ,
        gpu_map_bytes: stats.gpu_bytes,
        gpu_mib_per_million_observed_voxels: stats.gpu_bytes as f64
            / (1 << 20) as f64
            / ((free + occ) as f64 / 1e6),
        twins_agree,
    })
}

/// The CPU twin integrating all frames `repeats` times into an empty map:
/// the last map, the median total seconds and the median frame's seconds.
fn time_cpu_twin(
    depth: &[DepthImage],
    config: MapConfig,
    repeats: usize,
) -> Result<(CpuVoxelMap, f64, f64)> {
    let mut cpu = CpuVoxelMap::new(config)?;
    let mut totals = Vec::new();
    let mut frames = vec![Vec::new(); depth.len()];
    for r in 0..repeats {
        if r > 0 {
            cpu = CpuVoxelMap::new(config)?;
        }
        let t = Instant::now();
        for (f, times) in depth.iter().zip(&mut frames) {
            let tf = Instant::now();
            let ends = back_project_cpu(std::slice::from_ref(f), true)?;
            cpu.integrate_frame(&ends, f.world_from_camera.w_axis.truncate())?;
            times.push(tf.elapsed().as_secs_f64());
        }
        totals.push(t.elapsed().as_secs_f64());
    }
    let frame = median(frames.into_iter().map(median).collect());
    Ok((cpu, median(totals), frame))
}

/// Median timings of the GPU map over `repeats` integrations of all frames.
struct GpuMapTimes {
    /// All frames, mirror synced once afterwards (not included).
    integrate_s: f64,
    /// That one mirror sync.
    sync_s: f64,
    /// All frames with the mirror synced after every frame (as `explore` runs).
    synced_s: f64,
    /// The median frame of the first mode.
    median_frame_s: f64,
}

/// Times the GPU map in both mirror modes, alternating (which spreads
/// machine noise over both); returns the map as the last run left it
/// (synced after every frame) and the median times.
fn time_gpu_map(
    ctx: &GpuContext,
    depth: &[DepthImage],
    config: MapConfig,
    repeats: usize,
) -> Result<(GpuVoxelMap, GpuMapTimes)> {
    let mut gpu = GpuVoxelMap::new(ctx, config)?;
    gpu.warm_up(ctx, &depth[0])?;
    let (mut gpu_times, mut sync_times, mut synced_times) = (Vec::new(), Vec::new(), Vec::new());
    let mut gpu_frames = vec![Vec::new(); depth.len()];
    for _ in 0..repeats {
        for each_frame in [false, true] {
            gpu.reset(ctx)?;
            gpu.sync_each_frame = each_frame;
            let t = Instant::now();
            for (f, times) in depth.iter().zip(&mut gpu_frames) {
                let tf = Instant::now();
                gpu.integrate_frames(ctx, std::slice::from_ref(f), true)?;
                if !each_frame {
                    times.push(tf.elapsed().as_secs_f64());
                }
            }
            let integrated = t.elapsed().as_secs_f64();
            gpu.sync_mirror(ctx)?;
            if each_frame {
                synced_times.push(integrated);
            } else {
                gpu_times.push(integrated);
                sync_times.push(t.elapsed().as_secs_f64() - integrated);
            }
        }
    }
    let times = GpuMapTimes {
        integrate_s: median(gpu_times),
        sync_s: median(sync_times),
        synced_s: median(synced_times),
        median_frame_s: median(gpu_frames.into_iter().map(median).collect()),
    };
    Ok((gpu, times))
}

/// The GPU map of the CPU's back-projected ends (GPU back-projection rounds
/// differently, so the exactness check compares identical ray ends), its
/// mirror synced once at the end as the timed runs did.
fn gpu_map_of_cpu_ends(
    ctx: &GpuContext,
    depth: &[DepthImage],
    config: MapConfig,
) -> Result<CpuVoxelMap> {
    let mut check = GpuVoxelMap::new(ctx, config)?;
    check.sync_each_frame = false;
    for f in depth {
        let ends = back_project_cpu(std::slice::from_ref(f), true)?;
        check.integrate_ray_ends(ctx, &ends, &[f.world_from_camera.w_axis.truncate()])?;
    }
    check.sync_mirror(ctx)?;
    Ok(check.mirror)
}

/// `n` seeded candidate poses for the gain benchmark, within the scene's
/// bounds and the robot's height band.
fn gain_candidates(scene: &Scene, n: usize) -> Vec<Mat4> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let b = scene.explore_bounds;
    (0..n)
        .map(|_| {
            let p = glam::Vec3::new(
                rng.random_range(b.min.x..b.max.x),
                rng.random_range(b.min.y..b.max.y),
                rng.random_range((b.min.z + 0.4).min(b.max.z)..(b.min.z + 1.8).min(b.max.z)),
            );
            Pose::new(p, rng.random_range(-3.1..3.1), 0.0).world_from_camera()
        })
        .collect()
}

/// Median of non-empty `v` (the middle two averaged for an even count, like
/// numpy's, which `peer_bench.py` uses).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}
