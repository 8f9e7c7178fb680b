//! occupancy_raycast.wgsl + voxel_hash.wgsl (the GPU map) against the CPU
//! twin: identical voxel key sets and states, identical point-store sums,
//! also across table growth.

mod common;

use common::{assert_same_map, cpu_map};

use glam::{Vec3, Vec4};
use scage::map::hash_table::{TableLimits, shard_slots};
use scage::map::{CpuVoxelMap, GpuVoxelMap, MapChoice, MapConfig, RobotMap, VoxelState};
use scage::scene::Scene;
use scage::scene::bvh::FlatBvh;
use scage::sensor::back_project::{BackProjector, back_project_cpu};
use scage::sensor::camera::{Intrinsics, Pose};
use scage::sensor::depth::DepthImage;
use scage::sim::render_cpu::render_depth_cpu;

/// Ray ends of a few rendered frames of `scene` (from its start poses, turning).
pub fn frames_of(scene: &Scene, n: usize, k: &Intrinsics) -> (Vec<Vec4>, Vec<Vec3>) {
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let poses: Vec<_> = (0..n)
        .map(|i| {
            let s = scene.start_poses[i % scene.start_poses.len()];
            Pose::new(
                s.position,
                s.yaw_rad + i as f32 * 0.9,
                0.2 * (i as f32).sin(),
            )
            .world_from_camera()
        })
        .collect();
    let frames = render_depth_cpu(&bvh, k, &poses).unwrap();
    let ends = back_project_cpu(&frames, true).unwrap();
    (ends, poses.iter().map(|m| m.w_axis.truncate()).collect())
}

/// Depth frames of `proc:default` rendered (CPU twin) from each of its start poses.
fn start_pose_frames(k: &Intrinsics) -> (Vec<DepthImage>, Vec<Vec3>) {
    let scene = Scene::load("proc:default", &Default::default()).unwrap();
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let poses: Vec<_> = scene
        .start_poses
        .iter()
        .map(|p| p.world_from_camera())
        .collect();
    let frames = render_depth_cpu(&bvh, k, &poses).unwrap();
    (frames, poses.iter().map(|m| m.w_axis.truncate()).collect())
}

/// Default map settings with tiny initial tables, which force several
/// rehashes and reruns.
fn growing_config(discretize: bool) -> MapConfig {
    MapConfig {
        initial_blocks: 16,
        initial_points: 16,
        discretize,
        ..Default::default()
    }
}

#[test]
fn gpu_map_equals_cpu_twin_exactly_including_growth_and_split_tables() {
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let k = Intrinsics::from_fov(64, 48, 77.32f32.to_radians(), 5.0);
    let (ends, origins) = frames_of(&scene, 4, &k);
    // The block table in one binding, and split over four: 1 MiB bindings
    // hold 512 blocks, this map grows to 2048 block slots.
    for (discretize, split) in [(true, false), (false, false), (true, true), (false, true)] {
        let config = MapConfig {
            binding_limit_bytes: split.then_some(1 << 20),
            ..growing_config(discretize)
        };
        let mut gpu = GpuVoxelMap::new(&ctx, config).unwrap();
        gpu.integrate_ray_ends(&ctx, &ends, &origins).unwrap();
        let stats = gpu.stats();
        assert!(stats.grows >= 4, "expected growth, got {stats:?}");
        assert_eq!(stats.block_shards, if split { 4 } else { 1 }, "{stats:?}");
        let cpu = cpu_map(config, &ends, &origins);
        assert_same_map(&gpu.mirror, &cpu);
        // The whole GPU table, read back, equals the mirror built from per-frame updates.
        assert_same_map(&gpu.read_all(&ctx).unwrap(), &cpu);
        let (free, occ) = cpu.counts();
        assert!(free > 1000 && occ > 100, "free {free} occupied {occ}");
        assert_eq!(stats.blocks_used as usize, cpu.block_count());
        // The point table holds P̃ and nothing else (free-ray ends live in a per-frame set).
        assert_eq!(stats.points_used as usize, cpu.point_count());
        if discretize {
            assert!(
                stats.last_unique_ends > 100 && (stats.last_unique_ends as usize) < ends.len() / 4
            );
        }
    }
}

#[test]
fn shards_are_the_largest_power_of_two_of_slots_a_binding_holds() {
    let limits = TableLimits {
        max_binding: 1 << 20,
        max_shards: 4,
    };
    assert_eq!(shard_slots("blocks", 256, 512, limits).unwrap(), 256);
    assert_eq!(shard_slots("blocks", 2048, 512, limits).unwrap(), 512);
    let odd = TableLimits {
        max_binding: 3 << 19,
        ..limits
    };
    assert_eq!(shard_slots("blocks", 2048, 512, odd).unwrap(), 512);
    // A table that needs more shards than the kernels bind is a clear error.
    let e = shard_slots("blocks", 4096, 512, limits)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("blocks table") && e.contains("at most 4 buffers"),
        "{e}"
    );
}

#[test]
fn a_mirror_synced_only_on_request_ends_up_equal_to_the_cpu_twin() {
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let k = Intrinsics::from_fov(64, 48, 77.32f32.to_radians(), 5.0);
    let (ends, origins) = frames_of(&scene, 4, &k);
    let per = ends.len() / origins.len();
    for discretize in [true, false] {
        // Tables grow in the middle of frames too (the point store is synced
        // first, pending block slots are renumbered).
        let config = growing_config(discretize);
        let mut gpu = GpuVoxelMap::new(&ctx, config).unwrap();
        gpu.sync_each_frame = false;
        // Two frames, a sync, two more frames (entries seen in both halves
        // must be copied again), then the final sync.
        gpu.integrate_ray_ends(&ctx, &ends[..2 * per], &origins[..2])
            .unwrap();
        gpu.sync_mirror(&ctx).unwrap();
        assert_same_map(
            &gpu.mirror,
            &cpu_map(config, &ends[..2 * per], &origins[..2]),
        );
        gpu.integrate_ray_ends(&ctx, &ends[2 * per..], &origins[2..])
            .unwrap();
        let cpu = cpu_map(config, &ends, &origins);
        assert!(
            gpu.mirror.frames < 4 && gpu.mirror.observed_voxels() != cpu.observed_voxels(),
            "the mirror was synced without being asked"
        );
        gpu.sync_mirror(&ctx).unwrap();
        assert_same_map(&gpu.mirror, &cpu);
        assert_eq!(gpu.mirror.frames, 4);
        assert!(
            gpu.stats().grows >= 4,
            "expected growth, got {:?}",
            gpu.stats()
        );
        // The last sync lists each block it copied once.
        let mut blocks = gpu.last_touched.clone();
        blocks.sort_by_key(|b| b.to_array());
        blocks.dedup();
        assert!(!blocks.is_empty());
        assert_eq!(blocks.len(), gpu.last_touched.len());
    }
}

#[test]
fn back_projecting_inside_the_insert_pass_equals_back_projecting_first() {
    // integrate_frames (discretize) back-projects in map_from_depth.wgsl; the
    // same frames back-projected by back_project.wgsl and integrated as ray
    // ends must give the identical map, also for unusable depth values, rows
    // that are not a multiple of 64 pixels, and tables that grow. (Without
    // discretize, integrate_frames runs back_project.wgsl itself: same check.)
    let ctx = common::gpu();
    let k = Intrinsics::from_fov(71, 30, 77.32f32.to_radians(), 5.0);
    let (mut frames, origins) = start_pose_frames(&k);
    for (j, d) in frames[0].depth_m.iter_mut().enumerate().step_by(7) {
        *d = [f32::NAN, -1.0, 9.0, f32::INFINITY, 0.0][j % 5];
    }
    let bp = BackProjector::new(&ctx).unwrap();
    for (carve, discretize) in [(true, true), (false, true), (true, false)] {
        let config = growing_config(discretize);
        let mut fused = GpuVoxelMap::new(&ctx, config).unwrap();
        fused.integrate_frames(&ctx, &frames, carve).unwrap();
        let ends = bp.run(&ctx, &frames, carve).unwrap();
        let mut split = GpuVoxelMap::new(&ctx, config).unwrap();
        split.integrate_ray_ends(&ctx, &ends, &origins).unwrap();
        assert!(split.mirror.observed_voxels().len() > 1000);
        assert_same_map(&fused.mirror, &split.mirror);
        assert!(fused.stats().grows >= 2);
    }
}

#[test]
fn frames_far_from_the_world_origin_match_the_cpu_twin() {
    // Large negative and positive fixed-point coordinates (hundreds of metres
    // at 5 cm are ~10^5 fixed units) take the same voxels on both sides.
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let k = Intrinsics::from_fov(32, 24, 77.32f32.to_radians(), 5.0);
    let (ends, origins) = frames_of(&scene, 3, &k);
    let shift = Vec3::new(-731.3, 412.9, -37.1);
    let ends: Vec<Vec4> = ends
        .iter()
        .map(|e| (e.truncate() + shift).extend(e.w))
        .collect();
    let origins: Vec<Vec3> = origins.iter().map(|o| *o + shift).collect();
    let config = MapConfig::default();
    let mut gpu = GpuVoxelMap::new(&ctx, config).unwrap();
    gpu.integrate_ray_ends(&ctx, &ends, &origins).unwrap();
    let cpu = cpu_map(config, &ends, &origins);
    assert!(cpu.observed_voxels().len() > 1000);
    assert_same_map(&gpu.mirror, &cpu);
}

#[test]
fn rays_longer_than_the_listed_blocks_match_the_cpu_twin() {
    // At 1 cm a 5 m ray crosses ~60 blocks of 8³, more than the 48 a ray lists
    // at a time in occupancy_raycast.wgsl; it lists the rest in a second batch.
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let k = Intrinsics::from_fov(16, 12, 77.32f32.to_radians(), 5.0);
    let (ends, origins) = frames_of(&scene, 2, &k);
    let long = ends
        .iter()
        .zip(
            std::iter::repeat_n(origins[0], ends.len() / 2)
                .chain(std::iter::repeat_n(origins[1], ends.len() / 2)),
        )
        .filter(|(e, o)| (e.truncate() - *o).abs().max_element() > 48.0 * 8.0 * 0.01)
        .count();
    assert!(
        long > 10,
        "only {long} rays cross more than 48 blocks along an axis"
    );
    for discretize in [true, false] {
        let config = MapConfig {
            voxel_size_m: 0.01,
            discretize,
            ..Default::default()
        };
        let mut gpu = GpuVoxelMap::new(&ctx, config).unwrap();
        gpu.integrate_ray_ends(&ctx, &ends, &origins).unwrap();
        let cpu = cpu_map(config, &ends, &origins);
        assert_same_map(&gpu.mirror, &cpu);
        assert_eq!(gpu.stats().blocks_used as usize, cpu.block_count());
    }
}

#[test]
fn gpu_frame_integration_matches_cpu_on_rendered_depth() {
    let ctx = common::gpu();
    let k = Intrinsics::from_fov(48, 48, 77.32f32.to_radians(), 5.0);
    let (frames, origins) = start_pose_frames(&k);
    let mut gpu = GpuVoxelMap::new(&ctx, MapConfig::default()).unwrap();
    // integrate_frames back-projects on the GPU; the CPU side back-projects
    // with its twin.
    gpu.integrate_frames(&ctx, &frames, true).unwrap();
    let ends = back_project_cpu(&frames, true).unwrap();
    let cpu = cpu_map(MapConfig::default(), &ends, &origins);
    if ctx.float_exact_twins() {
        // On lavapipe the back-projection twins are bit-identical, so the maps are equal.
        assert_same_map(&gpu.mirror, &cpu);
        return;
    }
    let (g, c) = (gpu.mirror.observed_voxels(), cpu.observed_voxels());
    let gs: std::collections::HashMap<_, _> = g.into_iter().collect();
    let same = c.iter().filter(|(v, s)| gs.get(v) == Some(s)).count();
    // Another compiler may round the back-projection differently: a few ray
    // ends cross voxel boundaries, and each such end changes its whole ray.
    assert!(
        same as f64 > 0.95 * c.len() as f64,
        "{same} of {} voxels agree",
        c.len()
    );
}

/// The robot's map on either side ([`MapChoice`]): after the same rendered
/// frames and body-clearing rays, the same map and the same touched blocks,
/// and the same information gains for candidate poses.
#[test]
fn robot_map_on_the_cpu_twin_equals_the_gpu_map() {
    let ctx = common::gpu();
    let k = Intrinsics::from_fov(64, 48, 77.32f32.to_radians(), 5.0);
    let (frames, origins) = start_pose_frames(&k);
    let config = growing_config(true);
    let mut gpu = RobotMap::new(&ctx, config, MapChoice::Gpu).unwrap();
    let mut cpu = RobotMap::new(&ctx, config, MapChoice::Cpu).unwrap();
    assert_eq!((gpu.kind(), cpu.kind()), ("gpu", "cpu"));
    let body: Vec<Vec4> = scage::geom::sphere_directions(256)
        .into_iter()
        .map(|d| (origins[0] + d * 0.4).extend(scage::sensor::back_project::RAY_FREE))
        .collect();
    for map in [&mut gpu, &mut cpu] {
        map.integrate_ray_ends(&ctx, &body, &origins[..1]).unwrap();
    }
    for f in &frames {
        for map in [&mut gpu, &mut cpu] {
            map.integrate_frames(&ctx, std::slice::from_ref(f), true)
                .unwrap();
        }
        let mut touched = [gpu.last_touched().to_vec(), cpu.last_touched().to_vec()];
        for t in &mut touched {
            t.sort_by_key(|b| (b.z, b.y, b.x));
        }
        assert!(!touched[1].is_empty());
        if ctx.float_exact_twins() {
            assert_eq!(touched[0], touched[1]);
        }
    }
    assert!(cpu.mirror().observed_voxels().len() > 1000);
    if !ctx.float_exact_twins() {
        return; // the back-projection twins are bit-identical on lavapipe only
    }
    assert_same_map(gpu.mirror(), cpu.mirror());
    assert_eq!(gpu.mirror().surface_points(), cpu.mirror().surface_points());
    let grid = Intrinsics::from_fov(16, 16, 77.32f32.to_radians(), 5.0);
    let poses: Vec<_> = origins
        .iter()
        .map(|o| Pose::new(*o, 0.7, 0.0).world_from_camera())
        .collect();
    let g = gpu.gains(&ctx, &poses, &grid).unwrap();
    let c = cpu.gains(&ctx, &poses, &grid).unwrap();
    assert!(g.iter().any(|g| g.unknown_visits > 0));
    for (g, c) in g.iter().zip(&c) {
        assert_eq!(g.unknown_visits, c.unknown_visits);
        assert!((g.volume_m3 - c.volume_m3).abs() <= 1e-4 * c.volume_m3.max(1e-6));
    }
}

#[test]
fn occupied_wins_over_free_within_a_frame_and_log_odds_follow_octomap() {
    let config = MapConfig::default();
    let mut map = CpuVoxelMap::new(config).unwrap();
    let origin = Vec3::new(0.01, 0.01, 0.01);
    let target = Vec3::new(1.01, 0.01, 0.01);
    // One ray ends at `target`, another passes through it to 2 m.
    let ends = [target.extend(1.0), Vec3::new(2.01, 0.01, 0.01).extend(1.0)];
    map.integrate_frame(&ends, origin).unwrap();
    let v = map.voxel_at(target).unwrap();
    assert_eq!(map.state(v), VoxelState::Occupied);
    let l = scage::map::voxel::voxel_logodds(map.voxel_word(v));
    assert_eq!(l, config.l_hit(), "one hit update, no miss");
    // Repeated misses clamp at the minimum.
    for _ in 0..20 {
        map.integrate_frame(&[Vec3::new(2.01, 0.01, 0.01).extend(1.0)], origin)
            .unwrap();
    }
    assert_eq!(
        scage::map::voxel::voxel_logodds(map.voxel_word(v)),
        config.l_min()
    );
    assert_eq!(map.state(v), VoxelState::Free);
    // No-return rays carve free space up to the range end, which is free, not occupied.
    let far = Vec3::new(0.01, 3.01, 0.01);
    map.integrate_frame(&[far.extend(2.0)], origin).unwrap();
    assert_eq!(map.state_at(far), VoxelState::Free);
    assert_eq!(
        map.state_at(Vec3::new(0.01, 3.2, 0.01)),
        VoxelState::Unknown
    );
}

#[test]
fn bad_map_inputs_are_clear_errors() {
    let ctx = common::gpu();
    let e = MapConfig {
        voxel_size_m: 0.0,
        ..Default::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.contains("voxel_size_m"), "{e}");
    let e = MapConfig {
        prob_hit: 0.3,
        ..Default::default()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.contains("prob_hit"), "{e}");
    let mut map = CpuVoxelMap::new(MapConfig::default()).unwrap();
    let e = map
        .integrate_frame(&[Vec4::new(1.0, 0.0, 0.0, 1.0)], Vec3::NAN)
        .unwrap_err()
        .to_string();
    assert!(e.contains("origin"), "{e}");
    let e = map
        .integrate_frame(&[Vec4::new(1e7, 0.0, 0.0, 1.0)], Vec3::ZERO)
        .unwrap_err()
        .to_string();
    assert!(e.contains("range"), "{e}");
    let mut gpu = GpuVoxelMap::new(&ctx, MapConfig::default()).unwrap();
    let e = gpu
        .integrate_ray_ends(&ctx, &[Vec4::new(1e7, 0.0, 0.0, 1.0)], &[Vec3::ZERO])
        .unwrap_err()
        .to_string();
    assert!(e.contains("range"), "{e}");
    // NaN ray ends are skipped (w = 0 from back-projection), not errors.
    map.integrate_frame(
        &[Vec4::ZERO, Vec4::new(f32::NAN, 0.0, 0.0, 0.0)],
        Vec3::ZERO,
    )
    .unwrap();
    // A memory limit too small for the initial tables is refused up front.
    let tight = MapConfig {
        max_gpu_bytes: 1 << 20,
        ..Default::default()
    };
    let e = GpuVoxelMap::new(&ctx, tight)
        .err()
        .expect("should refuse")
        .to_string();
    assert!(e.contains("max_gpu_bytes"), "{e}");
    assert!(MapConfig::default().check_range(0.0).is_err());
    assert!(
        MapConfig::default()
            .check_range(100.0)
            .unwrap_err()
            .to_string()
            .contains("voxels")
    );
}
