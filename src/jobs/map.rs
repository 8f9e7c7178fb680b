//! `scage map`: render frames of a scene, integrate them into the GPU map,
//! and write the map's outputs and metrics.

use std::path::PathBuf;

use serde::Serialize;

use crate::error::Result;
use crate::export::write_atomic;
use crate::gpu::GpuContext;
use crate::map::export::{
    indoor_band, write_occupied_ply, write_octomap_bt, write_point_store_ply, write_top_down_png,
};
use crate::map::voxel_map::MapStats;
use crate::map::{GpuVoxelMap, MapConfig};
use crate::scene::{FreeSpaceRule, Scene};
use crate::sensor::camera::{Intrinsics, Pose};
use crate::sim::SimCamera;
use crate::sim::ground_truth::GroundTruth;
use crate::sim::metrics::{SurfaceMetrics, correct_coverage, coverage, surface_metrics};
use crate::sim::noise::DepthNoise;

/// Options of `scage map`.
#[derive(Clone, Debug)]
pub struct MapJob {
    /// Poses to capture; empty: `spin` yaw steps at each start pose.
    pub poses: Vec<Pose>,
    pub spin: usize,
    pub intrinsics: Intrinsics,
    pub map: MapConfig,
    pub noise: Option<(DepthNoise, u64)>,
    pub out_dir: PathBuf,
    /// Seed of the GT surface sampling.
    pub seed: u64,
}

/// What `scage map` writes to `metrics.json`.
#[derive(Debug, Serialize)]
pub struct MapSummary {
    pub scene: String,
    pub frames: usize,
    /// Coverage after each frame (fraction of GT free voxels observed).
    pub coverage_curve: Vec<f64>,
    pub coverage: f64,
    /// Fraction of GT free voxels held in a state ground truth agrees with
    /// ([`crate::sim::metrics::correct_coverage`]).
    pub correct_coverage: f64,
    /// The ground truth's free-space rule (recorded when it is not `flood`).
    #[serde(skip_serializing_if = "FreeSpaceRule::is_flood")]
    pub free_space: FreeSpaceRule,
    pub gt_free_volume_m3: f64,
    pub surface: SurfaceMetrics,
    pub free_voxels: usize,
    pub occupied_voxels: usize,
    pub point_store_points: usize,
    pub map: MapStats,
}

/// The poses `scage map` uses by default: `spin` yaw steps (looking 10° down) at each start pose.
pub fn spin_poses(scene: &Scene, spin: usize) -> Vec<Pose> {
    let n = spin.max(1);
    scene
        .starts_or_default()
        .iter()
        .flat_map(|s| (0..n).map(move |i| s.yaw_step(i, n, std::f32::consts::TAU, -0.17)))
        .collect()
}

/// Runs the job: map outputs (`occupied.ply`, `points.ply`, `map.bt`,
/// `topdown.png`) and `metrics.json` in `out_dir`.
pub fn map(ctx: &GpuContext, scene: &Scene, job: &MapJob) -> Result<MapSummary> {
    let poses = if job.poses.is_empty() {
        spin_poses(scene, job.spin)
    } else {
        job.poses.clone()
    };
    for (i, p) in poses.iter().enumerate() {
        p.validate(&format!("pose {i}"))?;
    }
    let gt = GroundTruth::build(scene, job.map.voxel_size_m, job.seed)?;
    let camera = SimCamera::new(ctx, scene, job.noise)?;
    let mut map = GpuVoxelMap::new(ctx, job.map)?;
    let bar = crate::progress::progress(poses.len() as u64, "integrating");
    let mut curve = Vec::new();
    for (i, p) in poses.iter().enumerate() {
        camera.capture_into(
            ctx,
            &mut map,
            &job.intrinsics,
            p.world_from_camera(),
            i as u64,
        )?;
        curve.push(coverage(&gt, &map.mirror));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let rec: Vec<glam::Vec3> = map
        .mirror
        .surface_points()
        .iter()
        .map(|p| p.position)
        .collect();
    let (free, occ) = map.mirror.counts();
    let dir = &job.out_dir;
    write_occupied_ply(&dir.join("occupied.ply"), &map.mirror)?;
    write_point_store_ply(&dir.join("points.ply"), &map.mirror, None)?;
    write_octomap_bt(&dir.join("map.bt"), &map.mirror)?;
    let b = scene.explore_bounds;
    write_top_down_png(
        &dir.join("topdown.png"),
        &map.mirror,
        &b,
        indoor_band(&b),
        3,
    )?;
    let summary = MapSummary {
        scene: scene.name.clone(),
        frames: poses.len(),
        coverage: curve.last().copied().unwrap_or(0.0),
        coverage_curve: curve,
        correct_coverage: correct_coverage(&gt, &map.mirror),
        free_space: scene.free_space,
        gt_free_volume_m3: gt.free_volume_m3(),
        surface: surface_metrics(&rec, &gt.surface_points),
        free_voxels: free,
        occupied_voxels: occ,
        point_store_points: rec.len(),
        map: map.stats(),
    };
    write_atomic(
        &dir.join("metrics.json"),
        &serde_json::to_vec_pretty(&summary).expect("serialisable"),
    )?;
    Ok(summary)
}
