//! Metrics and exports of the map: coverage rises as frames are integrated,
//! the reconstruction is close to the GT surface, Chamfer matches a brute
//! force, the GT free space is right on a known box, .bt round-trips.

mod common;

use glam::{IVec3, Vec3};
use rand::{Rng, SeedableRng};
use scage::map::export::{octomap_bt_bytes, parse_octomap_bt, top_down_rgb};
use scage::map::{GpuVoxelMap, MapConfig, VoxelState};
use scage::scene::bvh::FlatBvh;
use scage::scene::mesh::TriangleMesh;
use scage::scene::{FreeSpaceRule, Scene};
use scage::sensor::camera::{Intrinsics, Pose};
use scage::sim::ground_truth::{GroundTruth, triangle_box_overlap};
use scage::sim::metrics::{correct_coverage, coverage, surface_metrics};
use scage::sim::render::DepthRenderer;

#[test]
fn coverage_rises_and_reconstruction_matches_gt() {
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let gt = GroundTruth::build(&scene, 0.05, 1).unwrap();
    assert!(
        gt.free_count > 10_000 && gt.surface_points.len() > 10_000,
        "{} {}",
        gt.free_count,
        gt.surface_points.len()
    );
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let renderer = DepthRenderer::new(&ctx, &bvh).unwrap();
    let k = Intrinsics::from_fov(96, 96, 77.32f32.to_radians(), 5.0);
    let mut map = GpuVoxelMap::new(&ctx, MapConfig::default()).unwrap();
    let mut last = 0.0;
    let mut curve = Vec::new();
    for s in &scene.start_poses {
        for i in 0..6 {
            let pose = Pose::new(s.position, s.yaw_rad + i as f32 * 1.05, -0.2).world_from_camera();
            let frames = renderer.render(&ctx, &k, &[pose]).unwrap();
            map.integrate_frames(&ctx, &frames, true).unwrap();
            let c = coverage(&gt, &map.mirror);
            assert!(c >= last, "coverage fell from {last} to {c}");
            last = c;
            curve.push(c);
        }
    }
    assert!(
        curve[0] > 0.05 && last > 0.5 && last > 2.0 * curve[0],
        "coverage curve {curve:?}"
    );
    let rec: Vec<Vec3> = map
        .mirror
        .surface_points()
        .iter()
        .map(|p| p.position)
        .collect();
    let m = surface_metrics(&rec, &gt.surface_points);
    // Every reconstructed point lies on a GT surface (to within a voxel).
    assert!(m.accuracy_m2 < 5e-4 && m.precision_5cm > 0.97, "{m:?}");
    assert!(m.recall_5cm > 0.3 && m.chamfer_m2.is_finite(), "{m:?}");
}

#[test]
fn chamfer_matches_brute_force() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut pts = |n| {
        (0..n)
            .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()))
            .collect::<Vec<Vec3>>()
    };
    let (a, b) = (pts(300), pts(200));
    // Far and ordered along a line, as GT samples of an unseen room are
    // from a small map: each query's bound comes from its neighbour's nearest.
    let far: Vec<Vec3> = (0..2500)
        .map(|i| {
            Vec3::new(
                4.0 + 0.002 * i as f32,
                3.0 + 0.3 * (i as f32 * 0.1).sin(),
                0.5,
            )
        })
        .collect();
    let nearest = |p: &Vec3, set: &[Vec3]| {
        set.iter()
            .map(|q| p.distance_squared(*q))
            .fold(f32::INFINITY, f32::min) as f64
    };
    for (a, b) in [(&a, &b), (&a, &far), (&far, &a)] {
        let acc = a.iter().map(|p| nearest(p, b)).sum::<f64>() / a.len() as f64;
        let comp = b.iter().map(|p| nearest(p, a)).sum::<f64>() / b.len() as f64;
        let m = surface_metrics(a, b);
        // The tree and glam may round the f32 squared distance differently.
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9f64.max(1e-6 * y);
        assert!(
            close(m.accuracy_m2, acc) && close(m.completeness_m2, comp),
            "{m:?} vs brute force {acc} {comp}"
        );
        assert!(close(m.chamfer_e3, 1e3 * (acc + comp)));
    }
    assert!(surface_metrics(&[], &b).chamfer_m2.is_infinite());
}

/// A scene of axis-aligned solid boxes `(min, max)`, one start at
/// (1.0, 1.5, 1.2), exploring `bounds_max` from (−0.3, −0.3, −0.3).
fn room_of_boxes(
    name: &str,
    boxes: &[(Vec3, Vec3)],
    bounds_max: Vec3,
    free_space: FreeSpaceRule,
) -> Scene {
    let mut mesh = TriangleMesh::default();
    for (min, max) in boxes {
        scage::scene::solid::Solid::aabb(*min, *max).mesh_into(&mut mesh);
    }
    let (mesh, stats) = mesh.validated(name).unwrap();
    Scene {
        name: name.into(),
        mesh,
        stats,
        explore_bounds: scage::scene::mesh::Aabb::new(Vec3::splat(-0.3), bounds_max),
        start_poses: vec![Pose::new(Vec3::new(1.0, 1.5, 1.2), 0.0, 0.0)],
        step_budget: 10,
        procedural: None,
        free_space,
    }
}

/// A closed box room 2 x 3 x 2.5 m from two nested boxes' inner faces.
fn box_room() -> Scene {
    let boxes = [
        (Vec3::new(-0.1, -0.1, -0.1), Vec3::new(2.1, 3.1, 0.0)),
        (Vec3::new(-0.1, -0.1, 2.5), Vec3::new(2.1, 3.1, 2.6)),
        (Vec3::new(-0.1, -0.1, 0.0), Vec3::new(0.0, 3.1, 2.5)),
        (Vec3::new(2.0, -0.1, 0.0), Vec3::new(2.1, 3.1, 2.5)),
        (Vec3::new(0.0, -0.1, 0.0), Vec3::new(2.0, 0.0, 2.5)),
        (Vec3::new(0.0, 3.0, 0.0), Vec3::new(2.0, 3.1, 2.5)),
    ];
    room_of_boxes(
        "box",
        &boxes,
        Vec3::new(2.3, 3.3, 2.8),
        FreeSpaceRule::Flood,
    )
}

#[test]
fn gt_free_space_of_a_box_room_is_its_interior() {
    let gt = GroundTruth::build(&box_room(), 0.05, 0).unwrap();
    // Interior 2 x 3 x 2.5 m minus the boundary voxels touching the walls.
    let inner = (2.0 - 0.1) * (3.0 - 0.1) * (2.5 - 0.1);
    let v = gt.free_volume_m3();
    assert!(
        (v - inner).abs() < 0.03 * inner,
        "free volume {v} vs {inner}"
    );
    // Nothing outside the walls leaks in.
    assert!(gt.free_voxels().all(|v| v.x >= 0
        && v.x < 40
        && v.y >= 0
        && v.y < 60
        && v.z >= 0
        && v.z < 50));
    // Only the inner faces are observable: 2·(2·3 + 2·2.5 + 3·2.5) m² worth of samples.
    let area = 2.0 * (2.0 * 3.0 + 2.0 * 2.5 + 3.0 * 2.5);
    let per_m2 = gt.surface_points.len() as f32 / area;
    assert!(
        (per_m2 / scage::sim::ground_truth::SURFACE_SAMPLES_PER_M2 - 1.0).abs() < 0.1,
        "{per_m2}"
    );
}

/// [`box_room`] without its +X wall (a room cut open at one side, as the
/// Van Gogh room is), in bounds that reach 1.3 m past the opening and 0.2 m
/// past the other walls, the floor and the ceiling.
fn cut_away_room(free_space: FreeSpaceRule) -> Scene {
    room_of_boxes(
        "cut-away",
        &CUT_AWAY_ROOM_BOXES,
        Vec3::new(3.3, 3.3, 2.8),
        free_space,
    )
}

const CUT_AWAY_ROOM_BOXES: [(Vec3, Vec3); 5] = [
    (Vec3::new(-0.1, -0.1, -0.1), Vec3::new(2.0, 3.1, 0.0)),
    (Vec3::new(-0.1, -0.1, 2.5), Vec3::new(2.0, 3.1, 2.6)),
    (Vec3::new(-0.1, -0.1, 0.0), Vec3::new(0.0, 3.1, 2.5)),
    (Vec3::new(0.0, -0.1, 0.0), Vec3::new(2.0, 0.0, 2.5)),
    (Vec3::new(0.0, 3.0, 0.0), Vec3::new(2.0, 3.1, 2.5)),
];

/// [`cut_away_room`] with a pillar 0.8 m beyond the opening, outside the
/// roof: x 2.8–3.0, y 1.2–1.8, z 0–2 (its −X face looks into the room).
fn cut_away_room_facing_a_pillar(free_space: FreeSpaceRule) -> Scene {
    let mut boxes = CUT_AWAY_ROOM_BOXES.to_vec();
    boxes.push((Vec3::new(2.8, 1.2, 0.0), Vec3::new(3.0, 1.8, 2.0)));
    room_of_boxes("pillar", &boxes, Vec3::new(3.3, 3.3, 2.8), free_space)
}

#[test]
fn under_roof_free_space_stays_inside_a_cut_away_room() {
    let flood = GroundTruth::build(&cut_away_room(FreeSpaceRule::Flood), 0.05, 0).unwrap();
    let roofed = GroundTruth::build(&cut_away_room(FreeSpaceRule::UnderRoof), 0.05, 0).unwrap();
    // The flood leaves through the opening: it fills the space over the
    // ceiling, under the floor and behind the walls.
    let outside = |v: &IVec3| v.x < 0 || v.y < 0 || v.y >= 60 || v.z < 0 || v.z >= 50;
    assert!(
        flood.free_voxels().any(|v| v.z >= 52),
        "flood over the ceiling"
    );
    assert!(
        flood.free_voxels().any(|v| v.x < -2),
        "flood behind the -X wall"
    );
    assert!(flood.free_voxels().filter(outside).count() > 20_000);
    // Under the roof: the room up to the opening, nothing outside it.
    assert_eq!(roofed.free_voxels().filter(outside).count(), 0);
    assert!(roofed.free_voxels().all(|v| v.x <= 40));
    // 2 m up to the opening, less the boundary voxels at the other faces.
    let inner = 2.0 * (3.0 - 0.1) * (2.5 - 0.1);
    let v = roofed.free_volume_m3();
    assert!(
        (v - inner).abs() < 0.03 * inner,
        "under-roof free volume {v} vs {inner}"
    );
    assert!(
        roofed
            .free_voxels()
            .all(|v| flood.index(v).is_some_and(|i| flood.free[i]))
    );
    // The flood's surface holds the outer faces too, about twice the room's
    // 29.5 m² of inner faces; under the roof only what the room sees is
    // left (the inner faces, and the walls' 0.1 m ends at the opening).
    let per_m2 = |gt: &GroundTruth| {
        gt.surface_points.len() as f32 / 29.5 / scage::sim::ground_truth::SURFACE_SAMPLES_PER_M2
    };
    assert!(per_m2(&flood) > 1.8, "flood: {}", per_m2(&flood));
    assert!(
        (0.95..1.1).contains(&per_m2(&roofed)),
        "under the roof: {}",
        per_m2(&roofed)
    );
    let bits = |p: &Vec3| p.to_array().map(f32::to_bits);
    let flood_points: std::collections::HashSet<[u32; 3]> =
        flood.surface_points.iter().map(bits).collect();
    assert!(
        roofed
            .surface_points
            .iter()
            .all(|p| flood_points.contains(&bits(p)))
    );
}

#[test]
fn under_roof_surface_is_what_the_room_sees_through_its_opening() {
    let flood = GroundTruth::build(
        &cut_away_room_facing_a_pillar(FreeSpaceRule::Flood),
        0.05,
        0,
    )
    .unwrap();
    let roofed = GroundTruth::build(
        &cut_away_room_facing_a_pillar(FreeSpaceRule::UnderRoof),
        0.05,
        0,
    )
    .unwrap();
    let on_plane = |gt: &GroundTruth, x: f32, yz: (f32, f32, f32, f32)| {
        gt.surface_points
            .iter()
            .filter(|p| {
                (p.x - x).abs() < 1e-3
                    && (yz.0..=yz.1).contains(&p.y)
                    && (yz.2..=yz.3).contains(&p.z)
            })
            .count()
    };
    let samples_per = |area_m2: f32| area_m2 * scage::sim::ground_truth::SURFACE_SAMPLES_PER_M2;
    // The pillar's face towards the room (0.6 x 2 m) borders only free
    // space outside the roof, and the room sees it: it stays, whole.
    let pillar_front = (1.2, 1.8, 0.0, 2.0);
    let front = on_plane(&roofed, 2.8, pillar_front);
    assert!(front as f32 > 0.85 * samples_per(1.2), "{front}");
    assert_eq!(front, on_plane(&flood, 2.8, pillar_front));
    // Its back face, and the room's outer -X face (3.2 x 2.7 m), no camera
    // in the room sees: the flood counts them, the roofed surface does not
    // (but for samples within a millimetre of an edge, whose sight line
    // starts past the corner: a centimetre's band is left out).
    let inside = |r: (f32, f32, f32, f32)| (r.0 + 0.01, r.1 - 0.01, r.2 + 0.01, r.3 - 0.01);
    assert!(on_plane(&flood, 3.0, pillar_front) as f32 > 0.85 * samples_per(1.2));
    assert_eq!(on_plane(&roofed, 3.0, inside(pillar_front)), 0);
    let outer_wall = (-0.1, 3.1, -0.1, 2.6);
    assert!(on_plane(&flood, -0.1, outer_wall) as f32 > 0.85 * samples_per(8.6));
    assert_eq!(on_plane(&roofed, -0.1, inside(outer_wall)), 0);
    // Its top (0.2 x 0.6 m, 2 m up) the room sees over the opening's floor.
    let top = roofed
        .surface_points
        .iter()
        .filter(|p| (p.z - 2.0).abs() < 1e-3 && p.x > 2.8)
        .count();
    assert!(top as f32 > 0.85 * samples_per(0.12), "{top}");
}

#[test]
fn under_roof_free_space_of_a_closed_room_is_the_flood() {
    let mut room = box_room();
    let flood = GroundTruth::build(&room, 0.05, 0).unwrap();
    room.free_space = FreeSpaceRule::UnderRoof;
    let roofed = GroundTruth::build(&room, 0.05, 0).unwrap();
    assert_eq!(flood.free, roofed.free);
    assert_eq!(flood.surface_points, roofed.surface_points);
}

#[test]
fn under_roof_free_space_needs_a_roof_over_the_start() {
    let mut room = cut_away_room(FreeSpaceRule::UnderRoof);
    room.start_poses = vec![Pose::new(Vec3::new(2.8, 1.5, 1.2), 0.0, 0.0)];
    let e = GroundTruth::build(&room, 0.05, 0).unwrap_err().to_string();
    assert!(
        e.contains("no mesh above it") && e.contains("under-roof"),
        "{e}"
    );
    room.free_space = FreeSpaceRule::Flood;
    assert!(GroundTruth::build(&room, 0.05, 0).is_ok());
}

#[test]
fn free_space_rules_have_one_name_on_the_command_line_and_in_files() {
    use clap::ValueEnum;
    for rule in FreeSpaceRule::value_variants() {
        let cli = rule.to_possible_value().unwrap();
        assert_eq!(cli.get_name(), rule.name());
        assert_eq!(serde_json::to_value(rule).unwrap(), rule.name());
    }
}

#[test]
fn correct_coverage_leaves_out_occupied_voxels_in_free_air() {
    let room = box_room();
    let gt = GroundTruth::build(&room, 0.05, 0).unwrap();
    let mut map = scage::map::CpuVoxelMap::new(MapConfig::default()).unwrap();
    let o = Vec3::new(1.02, 1.52, 1.22);
    // Exact returns on the +X wall (x = 2.0): every occupied voxel is at the surface.
    let wall: Vec<_> = (0..400)
        .map(|i| Vec3::new(1.999, 0.3 + 0.006 * i as f32, 0.4 + 0.004 * i as f32).extend(1.0))
        .collect();
    map.integrate_frame(&wall, o).unwrap();
    let (c, cc) = (coverage(&gt, &map), correct_coverage(&gt, &map));
    assert!(c > 0.0 && (c - cc).abs() < 1e-12, "{c} {cc}");
    // Speckle: returns 0.5 m from the sensor in mid-air, as depth noise
    // scatters them; each marks a voxel occupied in GT free space.
    let dirs = scage::geom::sphere_directions(24);
    let speckle: Vec<_> = dirs.iter().map(|d| (o + *d * 0.5).extend(1.0)).collect();
    map.integrate_frame(&speckle, o).unwrap();
    let mut in_air: Vec<IVec3> = dirs
        .iter()
        .map(|d| scage::geom::floor_ivec3((o + *d * 0.5) / 0.05))
        .collect();
    in_air.sort_by_key(|v| v.to_array());
    in_air.dedup();
    assert!(
        in_air.iter().all(|v| map.state(*v) == VoxelState::Occupied),
        "every speckle voxel is occupied"
    );
    let (c2, cc2) = (coverage(&gt, &map), correct_coverage(&gt, &map));
    let speckle_share = in_air.len() as f64 / gt.free_count as f64;
    assert!(
        c2 > c && cc2 > cc,
        "the speckle's rays carve free space: {c2} {cc2}"
    );
    assert!(
        ((c2 - cc2) - speckle_share).abs() < 1e-12,
        "coverage − correct = {} against the speckle voxels' {speckle_share}",
        c2 - cc2
    );
}

#[test]
fn triangle_box_overlap_agrees_with_sampling() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let (mut positives, mut negatives) = (0, 0);
    for _ in 0..600 {
        let mut r = || {
            Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        let tri = [r(), r(), r()];
        let (c, h) = (r() * 0.5, Vec3::splat(0.3));
        let overlap = triangle_box_overlap(tri, c, h);
        let sampled = (0..=60).any(|i| {
            (0..=60 - i).any(|j| {
                let (u, v) = (i as f32 / 60.0, j as f32 / 60.0);
                let p = tri[0] + u * (tri[1] - tri[0]) + v * (tri[2] - tri[0]);
                ((p - c).abs() - h).max_element() <= 0.0
            })
        });
        // Sampling can only miss slivers, never invent overlaps.
        if sampled {
            assert!(
                overlap,
                "sampled inside the box, but no overlap: {tri:?} {c} {h}"
            );
            positives += 1;
        }
        // Clearly separated (by 1 cm): every vertex beyond one face plane of
        // the box, or the whole box on one side of the triangle's plane.
        let margin = 0.01;
        let beyond_a_face = (0..3).any(|axis| {
            tri.iter().all(|p| p[axis] > c[axis] + h[axis] + margin)
                || tri.iter().all(|p| p[axis] < c[axis] - h[axis] - margin)
        });
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let beyond_the_plane = n.length() > 1e-3 && {
            let n = n.normalize();
            (n.dot(c - tri[0])).abs() > h.dot(n.abs()) + margin
        };
        if beyond_a_face || beyond_the_plane {
            assert!(!overlap, "clearly separated, but overlap: {tri:?} {c} {h}");
            negatives += 1;
        }
    }
    // Both kinds of case are exercised.
    assert!(
        positives > 50 && negatives > 50,
        "{positives} / {negatives}"
    );
}

#[test]
fn octomap_bt_round_trips_and_top_down_shows_states() {
    let mut map = scage::map::CpuVoxelMap::new(MapConfig::default()).unwrap();
    let o = Vec3::new(0.02, 0.02, 1.02);
    let ends: Vec<_> = (0..100)
        .map(|i| Vec3::new(1.52, -0.5 + 0.01 * i as f32, 1.02).extend(1.0))
        .collect();
    map.integrate_frame(&ends, o).unwrap();
    let bytes = octomap_bt_bytes(&map).unwrap();
    assert!(bytes.starts_with(b"# Octomap OcTree binary file\n"));
    let (res, leaves) = parse_octomap_bt(&bytes).unwrap();
    assert_eq!(res, 0.05);
    let mut expect: Vec<(IVec3, bool)> = map
        .observed_voxels()
        .into_iter()
        .map(|(v, s)| (v, s == VoxelState::Occupied))
        .collect();
    let mut got = leaves;
    expect.sort_by_key(|(v, _)| v.to_array());
    got.sort_by_key(|(v, _)| v.to_array());
    assert_eq!(got, expect);
    let b = scage::scene::mesh::Aabb::new(Vec3::new(-0.5, -1.0, 0.0), Vec3::new(2.0, 1.0, 2.0));
    let (w, h, rgb) = top_down_rgb(&map, &b, (0.0, 2.0));
    assert_eq!((w, h), (50, 40));
    let px: std::collections::HashSet<[u8; 3]> =
        rgb.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert_eq!(px.len(), 3, "unknown, free and occupied all appear");
}

/// A map of one frame of `rays` random hits 0.5–2.5 m around a sensor at
/// 1 m height (seeded).
fn map_of_random_hits(seed: u64, rays: usize) -> scage::map::CpuVoxelMap {
    let mut map = scage::map::CpuVoxelMap::new(MapConfig::default()).unwrap();
    let o = Vec3::new(0.02, 0.02, 1.02);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let ends: Vec<_> = (0..rays)
        .map(|_| {
            let d = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.6..0.6),
            );
            (o + d.normalize() * rng.random_range(0.5..2.5)).extend(1.0)
        })
        .collect();
    map.integrate_frame(&ends, o).unwrap();
    map
}

#[test]
fn unsorted_visit_of_observed_voxels_equals_the_sorted_list_in_a_height_band() {
    let map = map_of_random_hits(5, 400);
    // A band that cuts through blocks (blocks are 8 voxels tall).
    let (z0, z1) = (13, 27);
    let mut want: Vec<(IVec3, VoxelState)> = map
        .observed_voxels()
        .into_iter()
        .filter(|(v, _)| (z0..z1).contains(&v.z))
        .collect();
    let mut got = Vec::new();
    map.visit_observed((z0, z1), &mut |v, s| got.push((v, s)));
    assert!(want.len() > 100 && want.len() < map.observed_voxels().len());
    want.sort_by_key(|(v, _)| v.to_array());
    got.sort_by_key(|(v, _)| v.to_array());
    assert_eq!(got, want);
}

/// The top-down picture's column states equal the strongest state of each
/// column's observed voxels in the band, read voxel by voxel from the sorted
/// list, on a rectangle that cuts through blocks on every side.
#[test]
fn column_states_are_the_strongest_state_of_each_column_in_the_band() {
    let map = map_of_random_hits(6, 600);
    let (z0, z1) = (13, 27);
    let (lo, size) = ((-37, -29), (61u32, 53u32));
    let mut want = vec![0u8; (size.0 * size.1) as usize];
    for (v, s) in map.observed_voxels() {
        let (x, y) = (v.x - lo.0, v.y - lo.1);
        if (z0..z1).contains(&v.z) && x >= 0 && y >= 0 && x < size.0 as i32 && y < size.1 as i32 {
            let cell = &mut want[(y * size.0 as i32 + x) as usize];
            *cell = (*cell).max(s as u8);
        }
    }
    let got = map.column_states(lo, size, (z0, z1));
    assert_eq!(got, want);
    let occupied = want
        .iter()
        .filter(|&&s| s == VoxelState::Occupied as u8)
        .count();
    let free = want
        .iter()
        .filter(|&&s| s == VoxelState::Free as u8)
        .count();
    assert!(
        occupied > 20 && free > 200,
        "{occupied} occupied, {free} free columns"
    );
}
