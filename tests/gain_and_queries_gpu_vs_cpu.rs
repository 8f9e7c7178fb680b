//! info_gain.wgsl against its CPU twin on a map built from rendered frames;
//! geometric sanity of the gain, the typed map queries and frontiers.

mod common;

use glam::{Mat4, Vec3};
use rand::{Rng, SeedableRng};
use scage::map::MapView;
use scage::map::info_gain::{InfoGain, info_gain_cpu};
use scage::map::{CpuVoxelMap, GpuVoxelMap, MapConfig, VoxelState};
use scage::scene::Scene;
use scage::scene::bvh::FlatBvh;
use scage::sensor::back_project::back_project_cpu;
use scage::sensor::camera::{Intrinsics, Pose};
use scage::sim::render_cpu::render_depth_cpu;

fn built_map_with(ctx: &scage::gpu::GpuContext, config: MapConfig) -> (Scene, GpuVoxelMap) {
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let k = Intrinsics::from_fov(64, 64, 77.32f32.to_radians(), 5.0);
    let s = scene.start_poses[0];
    let poses: Vec<Mat4> = (0..3)
        .map(|i| Pose::new(s.position, s.yaw_rad + i as f32 * 1.3, 0.0).world_from_camera())
        .collect();
    let frames = render_depth_cpu(&bvh, &k, &poses).unwrap();
    let ends = back_project_cpu(&frames, true).unwrap();
    let mut map = GpuVoxelMap::new(ctx, config).unwrap();
    let origins: Vec<Vec3> = poses.iter().map(|m| m.w_axis.truncate()).collect();
    map.integrate_ray_ends(ctx, &ends, &origins).unwrap();
    (scene, map)
}

fn built_map(ctx: &scage::gpu::GpuContext) -> (Scene, GpuVoxelMap) {
    built_map_with(ctx, MapConfig::default())
}

fn candidate_poses(scene: &Scene, n: usize) -> Vec<Mat4> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let b = scene.explore_bounds;
    (0..n)
        .map(|_| {
            let p = Vec3::new(
                rng.random_range(b.min.x..b.max.x),
                rng.random_range(b.min.y..b.max.y),
                rng.random_range(0.5..1.8),
            );
            Pose::new(p, rng.random_range(-3.1..3.1), rng.random_range(-0.5..0.5))
                .world_from_camera()
        })
        .collect()
}

#[test]
fn gpu_info_gain_matches_cpu_twin() {
    let ctx = common::gpu();
    check_gain_against_cpu(&ctx, built_map(&ctx));
}

#[test]
fn gpu_info_gain_on_a_block_table_split_over_bindings_matches_cpu_twin() {
    let ctx = common::gpu();
    let split = MapConfig {
        initial_blocks: 16,
        initial_points: 16,
        binding_limit_bytes: Some(1 << 20),
        ..Default::default()
    };
    let (scene, map) = built_map_with(&ctx, split);
    assert!(map.block_shards() >= 2, "{:?}", map.stats());
    check_gain_against_cpu(&ctx, (scene, map));
}

fn check_gain_against_cpu(ctx: &scage::gpu::GpuContext, (scene, map): (Scene, GpuVoxelMap)) {
    let grid = Intrinsics::from_fov(24, 24, 77.32f32.to_radians(), 5.0);
    let poses = candidate_poses(&scene, 20);
    let gpu = InfoGain::new(ctx)
        .unwrap()
        .compute(ctx, &map, &poses, &grid)
        .unwrap();
    let cpu = info_gain_cpu(&map.mirror, &poses, &grid).unwrap();
    assert_eq!(gpu.len(), 20);
    let mut nonzero = 0;
    for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
        assert_eq!(
            g.unknown_visits, c.unknown_visits,
            "pose {i}: visit counts differ"
        );
        assert!(
            (g.volume_m3 - c.volume_m3).abs() <= 1e-4 * c.volume_m3.max(1e-6),
            "pose {i}: {g:?} vs {c:?}"
        );
        nonzero += (c.unknown_visits > 0) as usize;
    }
    assert!(nonzero > 5, "only {nonzero} candidates see unknown space");
}

#[test]
fn gain_of_an_empty_map_is_the_frustum_volume() {
    // With nothing known, every ray runs to the range: volume ≈ (2 tan(h/2))(2 tan(v/2)) d³ / 3.
    let map = CpuVoxelMap::new(MapConfig::default()).unwrap();
    let fov = 60f32.to_radians();
    let grid = Intrinsics::from_fov(64, 64, fov, 3.0);
    let pose = Pose::new(Vec3::new(0.5, 0.5, 1.0), 0.3, 0.0).world_from_camera();
    let g = info_gain_cpu(&map, &[pose], &grid).unwrap()[0];
    let t = (0.5 * fov).tan();
    let frustum = (2.0 * t) * (2.0 * t) * 27.0 / 3.0;
    assert!(
        (g.volume_m3 - frustum as f64).abs() < 0.08 * frustum as f64,
        "{} vs {frustum}",
        g.volume_m3
    );
    // A finer ray grid estimates the same volume (no double counting near the camera).
    let fine = info_gain_cpu(&map, &[pose], &Intrinsics::from_fov(128, 128, fov, 3.0)).unwrap()[0];
    assert!((fine.volume_m3 - g.volume_m3).abs() < 0.03 * g.volume_m3);
    assert!(
        fine.unknown_visits > 3 * g.unknown_visits,
        "visits grow with rays, volume does not"
    );
}

#[test]
fn gain_drops_after_looking() {
    let ctx = common::gpu();
    let (scene, map) = built_map(&ctx);
    let grid = Intrinsics::from_fov(32, 32, 77.32f32.to_radians(), 5.0);
    let s = scene.start_poses[0];
    // The first integrated view reveals little new; its opposite direction was not looked at.
    let seen = Pose::new(s.position, s.yaw_rad, 0.0).world_from_camera();
    let unseen = Pose::new(s.position, s.yaw_rad - 1.9, 0.0).world_from_camera();
    let g = info_gain_cpu(&map.mirror, &[seen, unseen], &grid).unwrap();
    assert!(g[0].volume_m3 < 0.5 * g[1].volume_m3, "{g:?}");
}

#[test]
fn queries_answer_the_geometry() {
    let mut map = CpuVoxelMap::new(MapConfig::default()).unwrap();
    let o = Vec3::new(0.01, 0.01, 1.01);
    // A fan of rays to a wall at x = 2 m.
    let ends: Vec<_> = (0..200)
        .map(|i| Vec3::new(2.01, -0.5 + 0.005 * i as f32, 1.01).extend(1.0))
        .collect();
    map.integrate_frame(&ends, o).unwrap();
    assert_eq!(
        map.state_at(Vec3::new(2.02, 0.0, 1.01)),
        VoxelState::Occupied
    );
    assert!(map.sphere_free(Vec3::new(1.0, 0.0, 1.01), 0.01).unwrap());
    assert!(
        !map.sphere_free(Vec3::new(1.0, 0.0, 1.01), 0.5).unwrap(),
        "unknown around"
    );
    assert!(
        map.segment_free(o, Vec3::new(1.9, 0.0, 1.01), false)
            .unwrap()
    );
    assert!(
        !map.segment_free(o, Vec3::new(2.5, 0.0, 1.01), true)
            .unwrap()
    );
    let d = map
        .nearest_occupied(Vec3::new(1.8, 0.0, 1.01), 0.5)
        .unwrap()
        .unwrap();
    assert!((d - 0.2).abs() < 0.02, "{d}");
    assert_eq!(
        map.nearest_occupied(Vec3::new(0.5, 0.0, 1.01), 0.3)
            .unwrap(),
        None
    );
    // One fixed-point unit (1/16 voxel) from an occupied voxel's box: the
    // smallest nonzero raw answer is a distance, not a "free" flag.
    let wall = map.voxel_at(Vec3::new(2.02, 0.0, 1.01)).unwrap();
    let unit = map.voxel_size() / 16.0;
    let next_to_wall = Vec3::new(wall.x as f32 * map.voxel_size() - 0.5 * unit, 0.0, 1.01);
    let d = map.nearest_occupied(next_to_wall, 0.1).unwrap().unwrap();
    assert!(d > 0.0 && d <= unit, "{d} vs one unit {unit}");
    // Radii beyond the query limit are an error, not a slow scan.
    assert!(map.sphere_free(o, 5.0).is_err());
    // Frontiers: free voxels bordering unknown space exist around the carved fan.
    let f = map.frontiers(None);
    assert!(!f.is_empty());
    assert!(f.iter().all(|v| map.state(*v) == VoxelState::Free));
}
