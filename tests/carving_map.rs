//! The carving sensor model (`MapConfig::carving`, label suffix `+carve`):
//! misses outweigh hits, so the band of occupied voxels that noisy depth
//! puts in front of surfaces is carved, where OctoMap's model keeps it. The
//! GPU map applies it exactly as its CPU twin does.

mod common;

use common::{assert_same_map, cpu_map};

use glam::{IVec3, Vec3, Vec4};
use scage::map::{GpuVoxelMap, MapConfig, VoxelState};
use scage::scene::Scene;
use scage::scene::bvh::FlatBvh;
use scage::sensor::back_project::{RAY_HIT, back_project_cpu};
use scage::sensor::camera::{Intrinsics, Pose};
use scage::sim::ground_truth::GroundTruth;
use scage::sim::metrics::{correct_coverage, coverage, occupied_off_surface};
use scage::sim::noise::{DepthNoise, apply_depth_noise};
use scage::sim::render_cpu::render_depth_cpu;

/// One single-ray frame per range: a ray along +x from the origin ending in
/// a return `range_m` away.
fn wall_frames(ranges_m: &[f32]) -> (Vec<Vec4>, Vec<Vec3>) {
    let ends = ranges_m
        .iter()
        .map(|r| Vec4::new(*r, 0.02, 0.02, RAY_HIT))
        .collect();
    (ends, vec![Vec3::ZERO; ranges_m.len()])
}

#[test]
fn a_return_that_two_later_frames_pass_through_is_carved_only_by_the_carving_model() {
    // A wall at 1.12 m (voxel 22) seen once 12 cm too near (1.0 m, voxel
    // 20), then twice where it is: both later rays pass through voxel 20.
    let (ends, origins) = wall_frames(&[1.0, 1.12, 1.12]);
    let (near, wall) = (IVec3::new(20, 0, 0), IVec3::new(22, 0, 0));
    let ctx = common::gpu();
    for (config, near_state) in [
        // OctoMap: +0.85 for the hit, −0.41 twice: still occupied.
        (MapConfig::default(), VoxelState::Occupied),
        // Carving: +0.41, −0.85 twice: free.
        (MapConfig::default().carving(), VoxelState::Free),
    ] {
        let cpu = cpu_map(config, &ends, &origins);
        assert_eq!(cpu.state(near), near_state, "{config:?}");
        assert_eq!(cpu.state(wall), VoxelState::Occupied, "{config:?}");
        // Voxels the rays only crossed are free under both models.
        assert_eq!(cpu.state(IVec3::new(10, 0, 0)), VoxelState::Free);
        let mut gpu = GpuVoxelMap::new(&ctx, config).unwrap();
        gpu.integrate_ray_ends(&ctx, &ends, &origins).unwrap();
        assert_same_map(&gpu.mirror, &cpu);
    }
}

/// Noisy frames of `proc:tiny` from two of its positions, turning in steps
/// of 40° (neighbouring frames overlap by half the 77° field of view).
fn noisy_frames(scene: &Scene, k: &Intrinsics) -> (Vec<Vec4>, Vec<Vec3>) {
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let poses: Vec<_> = (0..18)
        .map(|i| {
            let s = scene.start_poses[0];
            let p = s.position + Vec3::new(0.4 * (i % 2) as f32, 0.0, 0.0);
            Pose::new(p, s.yaw_rad + (i / 2) as f32 * 40f32.to_radians(), 0.0).world_from_camera()
        })
        .collect();
    let clean = render_depth_cpu(&bvh, k, &poses).unwrap();
    let noisy: Vec<_> = clean
        .iter()
        .enumerate()
        .map(|(i, f)| apply_depth_noise(f, &DepthNoise::default(), 7, i as u64).unwrap())
        .collect();
    let ends = back_project_cpu(&noisy, true).unwrap();
    (ends, poses.iter().map(|m| m.w_axis.truncate()).collect())
}

#[test]
fn on_noisy_depth_the_carving_model_leaves_fewer_occupied_voxels_off_the_surface() {
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let k = Intrinsics::from_fov(96, 96, 77.32f32.to_radians(), 5.0);
    let (ends, origins) = noisy_frames(&scene, &k);
    let config = MapConfig::default();
    let gt = GroundTruth::build(&scene, config.voxel_size_m, 0).unwrap();
    let octomap = cpu_map(config, &ends, &origins);
    let carving = cpu_map(config.carving(), &ends, &origins);
    let (wrong_octomap, wrong_carving) = (
        occupied_off_surface(&gt, &octomap),
        occupied_off_surface(&gt, &carving),
    );
    assert!(
        wrong_octomap > 50 && 2 * wrong_carving < wrong_octomap,
        "occupied off the surface: OctoMap {wrong_octomap}, carving {wrong_carving}"
    );
    // Coverage counts those voxels as seen; correct coverage does not.
    for (map, wrong) in [(&octomap, wrong_octomap), (&carving, wrong_carving)] {
        let gap = coverage(&gt, map) - correct_coverage(&gt, map);
        assert!(
            (gap - wrong as f64 / gt.free_count as f64).abs() < 1e-12,
            "{gap} against {wrong}"
        );
    }
    assert!(
        correct_coverage(&gt, &carving) > correct_coverage(&gt, &octomap),
        "correct coverage: carving {}, OctoMap {}",
        correct_coverage(&gt, &carving),
        correct_coverage(&gt, &octomap)
    );
    // The GPU map applies the carving model as its twin does.
    let ctx = common::gpu();
    let mut gpu = GpuVoxelMap::new(&ctx, config.carving()).unwrap();
    gpu.integrate_ray_ends(&ctx, &ends, &origins).unwrap();
    assert_same_map(&gpu.mirror, &carving);
}
