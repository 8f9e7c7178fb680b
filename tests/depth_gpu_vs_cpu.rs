//! depth_render.wgsl against its CPU twin on seeded scenes and poses, plus
//! analytic checks (a plane at known distance) and the real shared meshes.

mod common;

use glam::{Mat4, Vec3};
use rand::{Rng, SeedableRng};
use scage::scene::Scene;
use scage::scene::bvh::FlatBvh;
use scage::scene::mesh::TriangleMesh;
use scage::sensor::camera::{Intrinsics, Pose};
use scage::sensor::depth::DepthImage;
use scage::sim::render::DepthRenderer;
use scage::sim::render_cpu::render_depth_cpu;

/// Pixels may differ only at silhouettes (a 4-neighbour jumps by > 2 cm or
/// has no return), and there at most `max_silhouette_fraction` of all pixels.
fn assert_depth_matches(gpu: &[DepthImage], cpu: &[DepthImage], max_silhouette_fraction: f64) {
    assert_eq!(gpu.len(), cpu.len());
    let mut silhouette_mismatch = 0usize;
    let mut total = 0usize;
    for (g, c) in gpu.iter().zip(cpu) {
        let (w, h) = (g.width() as i64, g.height() as i64);
        for v in 0..h {
            for u in 0..w {
                total += 1;
                let (a, b) = (g.at(u as u32, v as u32), c.at(u as u32, v as u32));
                if (a - b).abs() <= 1e-4 + 1e-5 * b {
                    continue;
                }
                let edge = [(0, 1), (0, -1), (1, 0), (-1, 0)].iter().any(|&(du, dv)| {
                    let (uu, vv) = (u + du, v + dv);
                    if uu < 0 || vv < 0 || uu >= w || vv >= h {
                        return true;
                    }
                    let n = c.at(uu as u32, vv as u32);
                    n == 0.0 || b == 0.0 || (n - b).abs() > 0.02
                });
                assert!(
                    edge,
                    "pixel ({u},{v}) differs away from a silhouette: gpu {a} cpu {b}"
                );
                silhouette_mismatch += 1;
            }
        }
    }
    let frac = silhouette_mismatch as f64 / total as f64;
    assert!(
        frac <= max_silhouette_fraction,
        "{frac:.5} of pixels differ at silhouettes"
    );
}

fn small_camera() -> Intrinsics {
    // Non-square on purpose, so width/height mix-ups show.
    Intrinsics::from_fov(120, 90, 77.32f32.to_radians(), 5.0)
}

fn seeded_poses(scene: &Scene, n: usize, seed: u64) -> Vec<Mat4> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let apt = scene.procedural.as_ref().expect("procedural scene");
    let mut poses: Vec<Mat4> = scene
        .start_poses
        .iter()
        .map(|p| p.world_from_camera())
        .collect();
    while poses.len() < n {
        let b = apt.interior;
        let p = Vec3::new(
            rng.random_range(b.min.x..b.max.x),
            rng.random_range(b.min.y..b.max.y),
            rng.random_range(0.4..1.8),
        );
        if apt.clearance(p) < 0.3 {
            continue;
        }
        let pose = Pose::new(p, rng.random_range(-3.1..3.1), rng.random_range(-0.6..0.6));
        poses.push(pose.world_from_camera());
    }
    poses
}

#[test]
fn gpu_depth_matches_cpu_twin_on_seeded_procedural_poses() {
    let ctx = common::gpu();
    for name in ["proc:tiny", "proc:default"] {
        let scene = Scene::load(name, &Default::default()).unwrap();
        let bvh = FlatBvh::build(&scene.mesh).unwrap();
        let poses = seeded_poses(&scene, 8, 11);
        let renderer = DepthRenderer::new(&ctx, &bvh).unwrap();
        // Odd sizes leave parts of the kernel's 2x2 pixel packets outside the image.
        let odd = Intrinsics::from_fov(37, 23, 77.32f32.to_radians(), 5.0);
        let mut gpu = Vec::new();
        for k in [odd, small_camera()] {
            gpu = renderer.render(&ctx, &k, &poses).unwrap();
            let cpu = render_depth_cpu(&bvh, &k, &poses).unwrap();
            assert_depth_matches(&gpu, &cpu, 0.002);
        }
        // Inside a closed apartment nearly every ray returns within 5 m.
        let valid: f32 = gpu.iter().map(|f| f.valid_fraction()).sum::<f32>() / gpu.len() as f32;
        assert!(valid > 0.5, "{name}: only {valid} of pixels have a return");
    }
}

/// One big quad at x = `x_m`, facing the camera.
fn wall_at(x_m: f32) -> TriangleMesh {
    TriangleMesh::new(
        vec![
            Vec3::new(x_m, -50.0, -50.0),
            Vec3::new(x_m, 50.0, -50.0),
            Vec3::new(x_m, 50.0, 50.0),
            Vec3::new(x_m, -50.0, 50.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

#[test]
fn depth_is_z_depth_of_a_plane_and_zero_beyond_range() {
    let ctx = common::gpu();
    let k = small_camera();
    let pose = Pose::new(Vec3::new(0.5, 0.0, 0.0), 0.0, 0.0).world_from_camera();
    for (wall_x, expect) in [(3.0f32, 2.5f32), (6.0, 0.0)] {
        let bvh = FlatBvh::build(&wall_at(wall_x)).unwrap();
        for frames in [
            DepthRenderer::new(&ctx, &bvh)
                .unwrap()
                .render(&ctx, &k, &[pose])
                .unwrap(),
            render_depth_cpu(&bvh, &k, &[pose]).unwrap(),
        ] {
            // z-depth (not ray length) is constant over a fronto-parallel plane.
            for &d in &frames[0].depth_m {
                assert!((d - expect).abs() < 1e-4, "depth {d}, expected {expect}");
            }
        }
    }
}

#[test]
fn batches_larger_than_one_dispatch_keep_pose_order() {
    let ctx = common::gpu();
    let k = Intrinsics::from_fov(16, 16, 1.2, 5.0);
    let bvh = FlatBvh::build(&wall_at(4.0)).unwrap();
    // Poses at different distances: frame i must see depth 4 - x_i.
    let xs: Vec<f32> = (0..37).map(|i| i as f32 * 0.05).collect();
    let poses: Vec<Mat4> = xs
        .iter()
        .map(|&x| Pose::new(Vec3::new(x, 0.0, 0.0), 0.0, 0.0).world_from_camera())
        .collect();
    let mut renderer = DepthRenderer::new(&ctx, &bvh).unwrap();
    renderer.max_poses_per_dispatch = 5;
    let frames = renderer.render(&ctx, &k, &poses).unwrap();
    assert_eq!(frames.len(), xs.len());
    for (f, x) in frames.iter().zip(&xs) {
        assert!((f.at(8, 8) - (4.0 - x)).abs() < 1e-4);
    }
}

#[test]
fn invalid_poses_and_cameras_are_clear_errors() {
    let ctx = common::gpu();
    let bvh = FlatBvh::build(&wall_at(3.0)).unwrap();
    let r = DepthRenderer::new(&ctx, &bvh).unwrap();
    let nan_pose = Mat4::from_cols_array(&[f32::NAN; 16]);
    let err = r
        .render(&ctx, &small_camera(), &[nan_pose])
        .unwrap_err()
        .to_string();
    assert!(err.contains("pose 0") && err.contains("NaN"), "{err}");
    let scaled = Mat4::from_scale(Vec3::splat(2.0));
    let err = r
        .render(&ctx, &small_camera(), &[scaled])
        .unwrap_err()
        .to_string();
    assert!(err.contains("rigid"), "{err}");
    let mut k = small_camera();
    k.max_depth_m = -1.0;
    let err = r
        .render(&ctx, &k, &[Mat4::IDENTITY])
        .unwrap_err()
        .to_string();
    assert!(err.contains("max depth"), "{err}");
}

fn check_real_mesh(rel: &str, pose: Pose, min_valid: f32) {
    let Some(path) = common::shared_real(rel) else {
        return;
    };
    let ctx = common::gpu();
    let scene = Scene::load(path.to_str().unwrap(), &Default::default()).unwrap();
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let k = small_camera();
    let poses = [pose.world_from_camera()];
    let gpu = DepthRenderer::new(&ctx, &bvh)
        .unwrap()
        .render(&ctx, &k, &poses)
        .unwrap();
    let cpu = render_depth_cpu(&bvh, &k, &poses).unwrap();
    assert_depth_matches(&gpu, &cpu, 0.002);
    let valid = gpu[0].valid_fraction();
    assert!(valid >= min_valid, "{rel}: {valid} of pixels have a return");
    for &d in gpu[0].depth_m.iter().filter(|d| **d > 0.0) {
        assert!(d > 0.05 && d <= 5.0, "{rel}: implausible depth {d}");
    }
}

#[test]
fn van_gogh_room_renders_from_inside() {
    // Z-up PLY; floor at z ~ 0, room spans x ~ 6.8 m. Look toward -X (a closed wall side).
    let Some(path) = common::shared_real("van_gogh_room/van-gogh-room.mesh.ply") else {
        return;
    };
    let scene = Scene::load(path.to_str().unwrap(), &Default::default()).unwrap();
    let c = scene.stats.bounds.center();
    let ext = scene.stats.bounds.extent();
    assert!((ext.z - 3.86).abs() < 0.05, "Z-up room height {ext:?}");
    let pose = Pose::new(
        Vec3::new(c.x, c.y, scene.stats.bounds.min.z + 1.2),
        std::f32::consts::PI,
        0.0,
    );
    check_real_mesh("van_gogh_room/van-gogh-room.mesh.ply", pose, 0.95);
}

#[test]
fn space_ship_hallway_glb_is_converted_to_z_up_and_renders() {
    let Some(path) = common::shared_real("space_ship_hallway/space_ship_hallway.glb") else {
        return;
    };
    let scene = Scene::load(path.to_str().unwrap(), &Default::default()).unwrap();
    let ext = scene.stats.bounds.extent();
    // 8.47 x 7.00 (up) x 29.16 in the Y-up file → x 8.47, y 29.16, z 7.00 here.
    assert!(
        (ext.x - 8.47).abs() < 0.05 && (ext.y - 29.16).abs() < 0.05 && (ext.z - 7.0).abs() < 0.05,
        "{ext:?}"
    );
    let c = scene.stats.bounds.center();
    check_real_mesh(
        "space_ship_hallway/space_ship_hallway.glb",
        Pose::new(c, 0.0, 0.0),
        0.95,
    );
}

#[test]
fn sim_camera_renders_with_the_chosen_implementation() {
    use scage::sim::{RendererChoice, SimCamera};
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let k = small_camera();
    let pose = seeded_poses(&scene, 1, 3)[0];
    let gpu = SimCamera::with_renderer(&ctx, &scene, None, RendererChoice::Gpu).unwrap();
    let cpu = SimCamera::with_renderer(&ctx, &scene, None, RendererChoice::Cpu).unwrap();
    let auto = SimCamera::new(&ctx, &scene, None).unwrap();
    assert!(gpu.renders_on_gpu() && !cpu.renders_on_gpu());
    // Auto: the twin on a CPU rasteriser, the kernel on a hardware GPU.
    assert_eq!(auto.renders_on_gpu(), !ctx.is_software());
    let (g, c) = (
        gpu.capture(&ctx, &k, pose, 0).unwrap(),
        cpu.capture(&ctx, &k, pose, 0).unwrap(),
    );
    assert_depth_matches(&[g], &[c], 0.002);
}
