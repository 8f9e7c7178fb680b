//! back_project.wgsl against its CPU twin, including invalid depth values.

mod common;

use glam::{Mat4, Vec3};
use rand::{Rng, SeedableRng};
use scage::sensor::back_project::{BackProjector, RAY_FREE, RAY_HIT, back_project_cpu};
use scage::sensor::camera::{Intrinsics, Pose};
use scage::sensor::depth::DepthImage;

fn frames(seed: u64) -> Vec<DepthImage> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let k = Intrinsics::from_fov(40, 30, 1.35, 5.0);
    (0..3)
        .map(|_| {
            let pose = Pose::new(
                Vec3::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(0.2..2.0),
                ),
                rng.random_range(-3.1..3.1),
                rng.random_range(-1.0..1.0),
            );
            let depth_m = (0..k.pixel_count())
                .map(|i| match i % 17 {
                    0 => 0.0,
                    1 => f32::NAN,
                    2 => f32::INFINITY,
                    3 => -1.0,
                    4 => 5.5, // beyond range
                    _ => rng.random_range(0.1..5.0),
                })
                .collect();
            DepthImage {
                depth_m,
                intrinsics: k,
                world_from_camera: pose.world_from_camera(),
            }
        })
        .collect()
}

#[test]
fn gpu_back_projection_matches_cpu_twin() {
    let ctx = common::gpu();
    let input = frames(5);
    for carve in [false, true] {
        let gpu = BackProjector::new(&ctx)
            .unwrap()
            .run(&ctx, &input, carve)
            .unwrap();
        let cpu = back_project_cpu(&input, carve).unwrap();
        assert_eq!(gpu.len(), cpu.len());
        let (mut hits, mut free) = (0, 0);
        for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
            assert_eq!(g.w, c.w, "kind differs at {i}: {g} vs {c}");
            if c.w > 0.5 {
                if c.w == RAY_HIT {
                    hits += 1
                } else {
                    free += 1
                }
                // On lavapipe the twin sums the pose product in the kernel's
                // order, bit for bit; another compiler may round differently.
                let tol = if ctx.float_exact_twins() {
                    0.0
                } else {
                    1e-5 * (1.0 + c.truncate().length())
                };
                assert!(
                    (g.truncate() - c.truncate()).length() <= tol,
                    "{i}: {g} vs {c}"
                );
            } else {
                assert_eq!(*g, glam::Vec4::ZERO);
            }
        }
        // Pixels with i % 17 >= 5 carry a valid depth; i % 17 == 0 are exact zeros.
        let per_frame = input[0].depth_m.len();
        let expected = input.len() * (0..per_frame).filter(|i| i % 17 >= 5).count();
        assert_eq!(hits, expected);
        let zeros = input.len() * (0..per_frame).filter(|i| i % 17 == 0).count();
        assert_eq!(free, if carve { zeros } else { 0 });
    }
}

#[test]
fn no_return_rays_end_at_the_sensor_range() {
    let k = Intrinsics::from_fov(5, 5, 1.2, 4.0);
    let pose = Pose::new(Vec3::new(0.0, 0.0, 1.0), 0.3, 0.1);
    let frame = DepthImage {
        depth_m: vec![0.0; k.pixel_count()],
        intrinsics: k,
        world_from_camera: pose.world_from_camera(),
    };
    let ends = back_project_cpu(&[frame], true).unwrap();
    let m = pose.world_from_camera().inverse();
    for e in &ends {
        assert_eq!(e.w, RAY_FREE);
        assert!((m.transform_point3(e.truncate()).z - 4.0).abs() < 1e-4);
    }
}

#[test]
fn back_projected_points_lie_on_the_camera_ray_at_the_given_depth() {
    let k = Intrinsics::from_fov(9, 7, 1.2, 5.0);
    let pose = Pose::new(Vec3::new(1.0, 2.0, 1.5), 0.7, -0.3);
    let m: Mat4 = pose.world_from_camera();
    let frame = DepthImage {
        depth_m: vec![2.0; k.pixel_count()],
        intrinsics: k,
        world_from_camera: m,
    };
    let pts = back_project_cpu(&[frame], false).unwrap();
    for (i, p) in pts.iter().enumerate() {
        let (u, v) = ((i % 9) as u32, (i / 9) as u32);
        let p_cam = m.inverse().transform_point3(p.truncate());
        assert!((p_cam.z - 2.0).abs() < 1e-5, "z-depth {}", p_cam.z);
        let expect = k.ray_dir_camera(u, v) * 2.0;
        assert!((p_cam - expect).length() < 1e-4);
    }
    // The centre pixel lands along the pose's forward direction.
    let centre = pts[3 * 9 + 4].truncate();
    assert!(((centre - pose.position).normalize() - pose.forward()).length() < 1e-3);
}

#[test]
fn mismatched_frames_are_rejected() {
    let mut input = frames(1);
    input[1].depth_m.pop();
    let err = back_project_cpu(&input, false).unwrap_err().to_string();
    assert!(err.contains("frame 1"), "{err}");
}
