//! The procedural apartment generator: determinism, structure, free start
//! poses and connectivity of all rooms through doorways.

use std::collections::VecDeque;

use glam::{Vec2, Vec3};
use scage::scene::Scene;
use scage::scene::procedural::{ApartmentSpec, generate};
use scage::scene::suite::{PROC_10, PROC_DEV, TRAINING_SEED_BASE, all_named};

#[test]
fn same_seed_same_mesh_different_seed_different_mesh() {
    let spec = ApartmentSpec::random(TRAINING_SEED_BASE + 3);
    let a = generate(&spec).unwrap();
    let b = generate(&spec).unwrap();
    assert_eq!(a.mesh, b.mesh);
    let c = generate(&ApartmentSpec::random(TRAINING_SEED_BASE + 4)).unwrap();
    assert_ne!(a.mesh, c.mesh);
}

#[test]
fn proc_10_and_proc_dev_have_ten_distinct_scenes_with_three_free_start_poses() {
    assert_eq!(PROC_10.len(), 10);
    let mut seeds: Vec<u64> = all_named().iter().map(|s| s.spec.seed).collect();
    seeds.sort();
    seeds.dedup();
    assert_eq!(seeds.len(), all_named().len(), "named scenes share a seed");
    assert!(
        seeds.iter().all(|&s| s < TRAINING_SEED_BASE),
        "a named seed collides with training seeds"
    );
    let mut names: Vec<&str> = all_named().iter().map(|s| s.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), all_named().len(), "named scenes share a name");
    // proc-dev: the test suite's sizes and budgets from other seeds.
    assert_eq!(PROC_DEV.len(), PROC_10.len());
    for (d, t) in PROC_DEV.iter().zip(&PROC_10) {
        assert_ne!(d.spec.seed, t.spec.seed);
        assert_eq!(
            (d.spec.size_m, d.spec.rooms, d.step_budget),
            (t.spec.size_m, t.spec.rooms, t.step_budget)
        );
    }
    for named in PROC_10.into_iter().chain(PROC_DEV) {
        let scene = Scene::load(&format!("proc:{}", named.name), &Default::default()).unwrap();
        let apt = scene.procedural.as_ref().unwrap();
        assert_eq!(scene.start_poses.len(), 3, "{}", named.name);
        assert!(scene.step_budget > 0);
        for p in &scene.start_poses {
            assert!(
                apt.interior.contains(p.position),
                "{}: start {p:?} outside",
                named.name
            );
            assert!(
                apt.clearance(p.position) >= 0.6 - 1e-4,
                "{}: start {p:?} too close to a surface",
                named.name
            );
            assert!((0.4..=1.8).contains(&p.position.z));
        }
        assert!(
            apt.rooms.len() >= named.spec.rooms.min(2),
            "{}: {} rooms",
            named.name,
            apt.rooms.len()
        );
    }
}

/// Cells (0.1 m) at the robot's height reachable from the first start pose
/// keeping 0.2 m from every solid; every room must be reachable.
#[test]
fn every_room_is_reachable_through_doorways() {
    let res = 0.1f32;
    for name in ["default", "tiny", "two-bed", "warren", "long"] {
        let scene = Scene::load(&format!("proc:{name}"), &Default::default()).unwrap();
        let apt = scene.procedural.as_ref().unwrap();
        let b = apt.interior;
        let (nx, ny) = ((b.extent().x / res) as usize, (b.extent().y / res) as usize);
        let z = scene.start_poses[0].position.z;
        let cell_center = |i: usize, j: usize| {
            Vec3::new(
                b.min.x + (i as f32 + 0.5) * res,
                b.min.y + (j as f32 + 0.5) * res,
                z,
            )
        };
        let free: Vec<bool> = (0..nx * ny)
            .map(|k| apt.clearance(cell_center(k % nx, k / nx)) > 0.2)
            .collect();
        let start = scene.start_poses[0].position;
        let s = (
            ((start.x - b.min.x) / res) as usize,
            ((start.y - b.min.y) / res) as usize,
        );
        let mut seen = vec![false; nx * ny];
        let mut queue = VecDeque::from([s]);
        seen[s.1 * nx + s.0] = true;
        while let Some((i, j)) = queue.pop_front() {
            for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                let (a, c) = (i as i64 + di, j as i64 + dj);
                if a < 0 || c < 0 || a >= nx as i64 || c >= ny as i64 {
                    continue;
                }
                let k = c as usize * nx + a as usize;
                if free[k] && !seen[k] {
                    seen[k] = true;
                    queue.push_back((a as usize, c as usize));
                }
            }
        }
        for room in &apt.rooms {
            let reachable = (0..nx * ny).any(|k| {
                let p = cell_center(k % nx, k / nx);
                seen[k] && p.truncate().cmpge(room.min).all() && p.truncate().cmple(room.max).all()
            });
            assert!(
                reachable,
                "{name}: room {room:?} is not reachable from {start}"
            );
        }
    }
}

#[test]
fn rooms_tile_the_footprint_and_walls_are_solid() {
    let scene = Scene::load("proc:two-bed", &Default::default()).unwrap();
    let apt = scene.procedural.unwrap();
    let area: f32 = apt.rooms.iter().map(|r| r.area()).sum();
    let total = apt.spec.size_m[0] * apt.spec.size_m[1];
    assert!(
        area < total && area > 0.9 * total,
        "rooms {area} of {total} m²"
    );
    // A point in an outer wall is inside a solid.
    assert_eq!(apt.clearance(Vec3::new(-0.1, 1.0, 1.0)), 0.0);
    // Just inside the floor slab is solid, just above it is not.
    let r = apt.rooms[0];
    let c = 0.5 * (r.min + r.max);
    assert_eq!(apt.clearance(c.extend(-0.05)), 0.0);
    assert!(apt.clearance(Vec2::new(r.min.x + 0.01, c.y).extend(0.5 * apt.spec.ceiling_m)) < 0.02);
}

#[test]
fn bad_specs_are_clear_errors() {
    let mut spec = ApartmentSpec::random(1);
    spec.size_m = [0.5, 4.0];
    let e = generate(&spec).unwrap_err().to_string();
    assert!(e.contains("apartment size"), "{e}");
    let mut spec = ApartmentSpec::random(1);
    spec.rooms = 0;
    assert!(generate(&spec).unwrap_err().to_string().contains("rooms"));
}

#[test]
fn the_house_is_open_to_the_sky_centred_on_the_origin_and_otherwise_the_same_apartment() {
    let house = Scene::load("proc:house", &Default::default()).unwrap();
    let spec = house.procedural.as_ref().unwrap().spec;
    assert!(spec.open_ceiling && spec.centred);
    let b = house.stats.bounds;
    assert!(
        (b.min.x + b.max.x).abs() < 1e-3 && (b.min.y + b.max.y).abs() < 1e-3,
        "{b:?}"
    );
    assert!(house.explore_bounds.min.x < -9.9 && house.explore_bounds.max.y > 9.9);
    // Nothing above the walls: no ceiling slab, no ceiling fans.
    assert!(b.max.z <= spec.ceiling_m + 1e-4, "{b:?}");
    assert_eq!(house.start_poses.len(), 3);
    // The same seeded draws as the closed apartment: its mesh minus the ceiling, shifted.
    let closed = generate(&ApartmentSpec {
        open_ceiling: false,
        centred: false,
        ..spec
    })
    .unwrap();
    let shift = Vec3::new(-10.0, -10.0, 0.0);
    let open = house.procedural.as_ref().unwrap();
    assert_eq!(open.rooms.len(), closed.rooms.len());
    for (o, c) in open.rooms.iter().zip(&closed.rooms) {
        assert!((o.min - (c.min + shift.truncate())).length() < 1e-4);
    }
    assert!(open.solids.len() < closed.solids.len());
    assert!(closed.mesh.bounds().max.z > spec.ceiling_m);
}

/// `proc:tiny` as if it were a mesh file: no start poses, no generator
/// knowledge, the mesh's bounds as explorable bounds.
fn tiny_as_mesh() -> (Scene, scage::scene::procedural::Apartment) {
    let mut scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let apt = scene.procedural.take().unwrap();
    scene.start_poses.clear();
    scene.explore_bounds = scene.stats.bounds;
    (scene, apt)
}

#[test]
fn starts_sampled_from_a_mesh_are_free_inside_and_spread() {
    use scage::scene::starts::{StartConfig, sample_starts};
    let (scene, apt) = tiny_as_mesh();
    let bvh = scage::scene::bvh::FlatBvh::build(&scene.mesh).unwrap();
    let cfg = StartConfig::default();
    let starts = sample_starts(&scene, &bvh, 3, 5, &cfg).unwrap();
    assert_eq!(starts.len(), 3);
    let robot = scage::episode::RobotConfig::default();
    for p in &starts {
        // The generator's exact clearance (the sampler only saw rays).
        assert!(apt.interior.contains(p.position), "{p:?} outside");
        assert!(
            apt.clearance(p.position) >= cfg.clearance_m - 0.05,
            "{p:?}: {}",
            apt.clearance(p.position)
        );
        assert!((p.position.z - (scene.explore_bounds.min.z + 1.2)).abs() < 1e-4);
        scage::episode::check_start(&scene, &bvh, p, &robot).unwrap();
    }
    for (i, a) in starts.iter().enumerate() {
        for b in &starts[i + 1..] {
            assert!(
                a.position.distance(b.position) > 1.0,
                "starts not spread: {a:?} {b:?}"
            );
        }
    }
    assert_eq!(
        starts,
        sample_starts(&scene, &bvh, 3, 5, &cfg).unwrap(),
        "same seed"
    );
    assert_ne!(
        starts,
        sample_starts(&scene, &bvh, 3, 6, &cfg).unwrap(),
        "other seed"
    );
}

/// `base` with another mesh and explore bounds, and the mesh's BVH.
fn with_mesh(
    base: &Scene,
    mesh: scage::scene::mesh::TriangleMesh,
    bounds: scage::geom::Aabb,
) -> (Scene, scage::scene::bvh::FlatBvh) {
    let mut scene = base.clone();
    scene.mesh = mesh;
    scene.explore_bounds = bounds;
    let bvh = scage::scene::bvh::FlatBvh::build(&scene.mesh).unwrap();
    (scene, bvh)
}

#[test]
fn impossible_starts_are_a_clear_error() {
    use scage::scene::mesh::TriangleMesh;
    use scage::scene::starts::{StartConfig, sample_starts};
    let (tiny, _) = tiny_as_mesh();
    // A bare floor: free everywhere, but nothing encloses it.
    let floor = TriangleMesh {
        positions: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(6.0, 0.0, 0.0),
            Vec3::new(6.0, 6.0, 0.0),
            Vec3::new(0.0, 6.0, 0.0),
            Vec3::new(0.0, 0.0, 3.0),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    };
    let (mut scene, bvh) = with_mesh(
        &tiny,
        floor,
        scage::geom::Aabb::new(Vec3::ZERO, Vec3::new(6.0, 6.0, 3.0)),
    );
    let cfg = StartConfig {
        candidates: 50,
        ..Default::default()
    };
    let e = sample_starts(&scene, &bvh, 3, 0, &cfg)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("found 0 valid start pose(s) of 3") && e.contains("50 outside"),
        "{e}"
    );
    // Too low to stand in.
    scene.explore_bounds = scage::geom::Aabb::new(Vec3::ZERO, Vec3::new(6.0, 6.0, 1.0));
    let e = sample_starts(&scene, &bvh, 3, 0, &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("Z-up"), "{e}");
    let e = sample_starts(&tiny, &bvh, 0, 0, &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("at least 1"), "{e}");
}

#[test]
fn a_cut_away_room_gets_starts_when_its_bounds_are_walls() {
    use scage::scene::mesh::TriangleMesh;
    use scage::scene::starts::{StartConfig, sample_starts};
    let (tiny, _) = tiny_as_mesh();
    // Floor, ceiling and three walls of a 6 × 4 × 3 m room; the +X wall is
    // missing, as in the Van Gogh room of ../shared.
    let (x, y, z) = (6.0, 4.0, 3.0);
    let quad = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| [a, b, c, a, c, d];
    let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let positions: Vec<Vec3> = [
        quad(v(0., 0., 0.), v(x, 0., 0.), v(x, y, 0.), v(0., y, 0.)),
        quad(v(0., 0., z), v(x, 0., z), v(x, y, z), v(0., y, z)),
        quad(v(0., 0., 0.), v(0., y, 0.), v(0., y, z), v(0., 0., z)),
        quad(v(0., 0., 0.), v(x, 0., 0.), v(x, 0., z), v(0., 0., z)),
        quad(v(0., y, 0.), v(x, y, 0.), v(x, y, z), v(0., y, z)),
    ]
    .concat();
    let triangles = (0..positions.len() as u32 / 3)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    let (scene, bvh) = with_mesh(
        &tiny,
        TriangleMesh {
            positions,
            triangles,
        },
        scage::geom::Aabb::new(Vec3::ZERO, v(x, y, z)),
    );
    let closed = StartConfig {
        candidates: 400,
        ..Default::default()
    };
    let e = sample_starts(&scene, &bvh, 3, 0, &closed)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--bounds-are-walls"), "{e}");
    let open = StartConfig {
        bounds_are_walls: true,
        ..closed
    };
    let starts = sample_starts(&scene, &bvh, 3, 0, &open).unwrap();
    assert_eq!(starts.len(), 3);
    for p in &starts {
        let q = p.position;
        // 0.6 m from the walls and from the open side alike.
        assert!(
            q.x >= 0.6 && q.x <= x - 0.6 && q.y >= 0.6 && q.y <= y - 0.6,
            "{p:?}"
        );
        assert!((q.z - 1.2).abs() < 1e-4, "{p:?}");
    }
    assert_eq!(starts, sample_starts(&scene, &bvh, 3, 0, &open).unwrap());
}
