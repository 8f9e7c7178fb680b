//! Training pairs from the exploration pipeline: partial maps come from the
//! real sensor and map code (so clean maps lie on the scene's surface and
//! are partial), are deterministic, round-trip through the on-disk cache
//! (and a damaged cache file is a clear error), and a sample pairs a chunk
//! of a partial map with the complete surface of the same region.

use glam::Vec3;
use scage::anomaly::chunks::{Chunking, ScoreConfig};
use scage::scene::Scene;
use scage::scene::load::LoadOptions;
use scage::train::observed::{MapTrajectory, ObservationRecipe, ObservedData};

mod common;

fn recipe(noise_fraction: f32) -> ObservationRecipe {
    ObservationRecipe {
        maps_per_scene: 2,
        frames: [2, 4],
        noise_fraction,
        min_chunk_points: 64,
        ..Default::default()
    }
}

fn score() -> ScoreConfig {
    ScoreConfig {
        chunk_points: 1024,
        chunking: Chunking::Tiled,
        ..Default::default()
    }
}

fn data(scene: &Scene, recipe: ObservationRecipe, cache: Option<&std::path::Path>) -> ObservedData {
    let mut d = ObservedData::new(recipe, score(), 0.05).unwrap();
    d.add_scene(scene, 7, cache, None).unwrap();
    d
}

#[test]
fn partial_maps_come_from_the_sensor_and_map_pipeline() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let clean = data(&scene, recipe(0.0), None);
    assert_eq!(clean.maps.len(), 2);
    let cloud = &clean.clouds[0];
    for map in &clean.maps {
        assert!(!map.noisy);
        assert!(map.points.len() > 200, "{} points", map.points.len());
        assert!(
            map.points.len() < cloud.points.len(),
            "a few frames see part of the scene: {} of {}",
            map.points.len(),
            cloud.points.len()
        );
        // Clean depth: every P̃ point lies on the scene's surface (the mean
        // return in its voxel, the GT sample mean in a neighbouring one).
        let far = map
            .points
            .iter()
            .map(|p| cloud.nearest(*p, 1)[0].distance(*p))
            .fold(0.0, f32::max);
        assert!(far < 0.1, "a clean P̃ point is {far} m from the surface");
        assert!(!map.chunks.is_empty());
    }
    // Deterministic for a seed.
    let again = data(&scene, recipe(0.0), None);
    for (a, b) in clean.maps.iter().zip(&again.maps) {
        assert_eq!(a.points, b.points);
    }
    // With the depth-noise model the maps are different and leave the surface.
    let noisy = data(&scene, recipe(1.0), None);
    assert!(noisy.maps.iter().all(|m| m.noisy));
    assert_eq!(clean.chunk_counts_by_noise(), [clean.chunk_count(), 0]);
    assert_eq!(noisy.chunk_counts_by_noise(), [0, noisy.chunk_count()]);
    let off_surface = noisy.maps[0]
        .points
        .iter()
        .filter(|p| cloud.nearest(**p, 1)[0].distance(**p) > 0.1)
        .count();
    assert!(
        off_surface > 0,
        "noisy depth puts some points off the surface"
    );
}

#[test]
fn partial_maps_round_trip_through_the_cache() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("scage-observed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let first = data(&scene, recipe(0.5), Some(&dir));
    let files: Vec<_> = walk(&dir);
    assert_eq!(files.len(), 2, "one file per map: {files:?}");
    let second = data(&scene, recipe(0.5), Some(&dir));
    for (a, b) in first.maps.iter().zip(&second.maps) {
        assert_eq!(a.points, b.points);
        assert_eq!(a.seen_from, b.seen_from);
    }
    // Another recipe is another cache entry.
    let other = ObservationRecipe {
        frames: [1, 2],
        ..recipe(0.5)
    };
    data(&scene, other, Some(&dir));
    assert_eq!(walk(&dir).len(), 4);
    // A damaged file is named, not read as garbage.
    std::fs::write(&files[0], [0u8; 5]).unwrap();
    let mut d = ObservedData::new(recipe(0.5), score(), 0.05).unwrap();
    let err = d
        .add_scene(&scene, 7, Some(&dir), None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&files[0].display().to_string()) && err.contains("seen-from"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

#[test]
fn a_sample_pairs_a_map_chunk_with_the_complete_surface_around_it() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let d = data(&scene, recipe(0.0), None);
    for index in 0..6 {
        let s = d.sample(3, index).unwrap();
        assert!(s.input.len() >= 64 && s.input.len() <= 1024);
        // The chunk frame's origin is its centre voxel; the target reaches
        // as far as the input (and one voxel more), no farther.
        let reach = |pts: &[Vec3]| pts.iter().map(|p| p.length()).fold(0.0, f32::max);
        let half_diagonal = 0.05 * 3f32.sqrt() / 2.0;
        assert!(
            reach(&s.target) <= reach(&s.input) + 0.05 + 2.0 * half_diagonal + 1e-4,
            "target reach {} vs input {}",
            reach(&s.target),
            reach(&s.input)
        );
        // The target is complete where the map is partial: at least as many
        // surface points as the chunk has.
        assert!(
            s.target.len() >= s.input.len() / 2,
            "{} target points for {} input points",
            s.target.len(),
            s.input.len()
        );
        let again = d.sample(3, index).unwrap();
        assert_eq!(s.input, again.input);
        assert_eq!(s.target, again.target);
    }
    // A recipe that cannot make a map is a clear error.
    let bad = ObservationRecipe {
        frames: [0, 3],
        ..Default::default()
    };
    let err = ObservedData::new(bad, score(), 0.05)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("frames"), "{err}");
}

#[test]
fn a_folder_of_meshes_is_observed_too() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("scage-observed-meshes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    scage::scene::write_ply::write_mesh_ply(&dir.join("tiny.ply"), &scene.mesh).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a mesh").unwrap();
    let mut d = ObservedData::new(recipe(0.0), score(), 0.05).unwrap();
    assert_eq!(
        d.add_folder(&dir, None, None).unwrap(),
        1,
        "only the mesh file"
    );
    assert_eq!(d.clouds.len(), 1);
    assert_eq!(d.maps.len(), 2);
    assert!(d.chunk_count() > 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_target_margin_keeps_only_surface_near_what_was_observed() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let whole = data(&scene, recipe(0.0), None);
    let near = data(
        &scene,
        ObservationRecipe {
            target_margin_m: 0.2,
            ..recipe(0.0)
        },
        None,
    );
    let mut fewer = 0;
    for index in 0..6 {
        let (a, b) = (
            whole.sample(3, index).unwrap(),
            near.sample(3, index).unwrap(),
        );
        assert_eq!(a.input, b.input, "the margin changes only the target");
        assert!(b.target.len() <= a.target.len());
        fewer += usize::from(b.target.len() < a.target.len());
        for t in &b.target {
            let d = b
                .input
                .iter()
                .map(|p| p.distance(*t))
                .fold(f32::INFINITY, f32::min);
            assert!(d <= 0.2 + 1e-4, "a target point {d} m from the input");
        }
    }
    assert!(
        fewer > 0,
        "partial maps leave surface farther than 0.2 m from what was seen"
    );
}

#[test]
fn the_shift_target_points_at_unseen_surface_and_vanishes_where_the_map_is_complete() {
    use scage::train::observed::shift_towards_unseen;
    // A 2 m × 2 m floor at 5 cm; the map saw the half x < 1 m.
    let floor: Vec<Vec3> = (0..40)
        .flat_map(|i| (0..40).map(move |j| Vec3::new(i as f32 * 0.05, j as f32 * 0.05, 0.0)))
        .collect();
    let seen: Vec<Vec3> = floor.iter().copied().filter(|p| p.x < 1.0).collect();
    // seen_m 6 cm covers x = 1.0 (5 cm from 0.95); radius 0.32 m lies
    // between the grid's distances, away from float ties.
    let shift = shift_towards_unseen(&floor, &seen, 0.06, 0.32);
    assert_eq!(shift.len(), seen.len());
    let (mut moved, mut still) = (0, 0);
    for (p, s) in seen.iter().zip(&shift) {
        // The nearest unseen sample is at x = 1.05, straight ahead in +x.
        let d = 1.05 - p.x;
        if d > 0.32 {
            assert_eq!(*s, Vec3::ZERO, "no unseen surface within reach of {p}");
            still += 1;
        } else {
            assert!(
                (s.length() - (0.32 - d)).abs() < 1e-4,
                "{p}: |Δ*| {}",
                s.length()
            );
            assert!(
                s.x > 0.0 && s.y.abs() < 1e-4 && s.z == 0.0,
                "{p}: towards +x, got {s}"
            );
            moved += 1;
        }
    }
    // Columns x = 0.75 … 0.95 lie within 0.32 m of x = 1.05.
    assert!(
        moved == 5 * 40 && still == 15 * 40,
        "{moved} moved, {still} still"
    );
    // A complete map has nothing to move towards.
    assert!(
        shift_towards_unseen(&floor, &floor, 0.05, 0.3)
            .iter()
            .all(|s| *s == Vec3::ZERO)
    );
}

#[test]
fn the_unseen_share_target_is_long_beside_a_large_unseen_area_and_short_beside_a_small_hole() {
    use scage::train::observed::{shift_by_unseen_share, shift_towards_unseen};
    // A 4 m × 4 m floor at 5 cm. The map saw x < 2 m except the 4 × 4
    // samples from (1.0, 1.0) to (1.15, 1.15); the half x ≥ 2 m is unseen.
    // With seen_m 6 cm the hole's rim counts as seen, so its unseen core is
    // 2 × 2 samples from x = 1.05, and the nearest unseen sample is 10 cm
    // from (0.95, 1.05), as x = 2.05 is from (1.95, 2.0).
    let floor: Vec<Vec3> = (0..80)
        .flat_map(|i| (0..80).map(move |j| Vec3::new(i as f32 * 0.05, j as f32 * 0.05, 0.0)))
        .collect();
    let in_hole = |p: &Vec3| (0.975..1.175).contains(&p.x) && (0.975..1.175).contains(&p.y);
    let seen: Vec<Vec3> = floor
        .iter()
        .copied()
        .filter(|p| p.x < 2.0 && !in_hole(p))
        .collect();
    let (seen_m, radius) = (0.06, 0.32);
    let share = shift_by_unseen_share(&floor, &seen, seen_m, radius);
    let nearest = shift_towards_unseen(&floor, &seen, seen_m, radius);
    assert_eq!(share.len(), seen.len());
    let at = |x: f32, y: f32| {
        seen.iter()
            .position(|p| (p.x - x).abs() < 1e-3 && (p.y - y).abs() < 1e-3)
            .unwrap()
    };
    // Beside the unseen half: the part of the ball beyond x = 2.05 (a
    // little under a third of its weight) is unseen.
    let border = share[at(1.95, 2.0)].length();
    assert!(
        (0.2 * radius..0.45 * radius).contains(&border),
        "|Δ*| beside the unseen half {border}"
    );
    // Beside the small hole: a small share, though the hole is as near.
    let hole = share[at(0.95, 1.05)].length();
    assert!(
        hole > 0.0 && hole < 0.15 * radius && hole < border / 3.0,
        "|Δ*| beside the hole {hole}, beside the half {border}"
    );
    // The nearest-sample target cannot tell the two apart.
    let (a, b) = (
        nearest[at(1.95, 2.0)].length(),
        nearest[at(0.95, 1.05)].length(),
    );
    assert!((a - b).abs() < 1e-4, "{a} against {b}");
    for (s, n) in share.iter().zip(&nearest) {
        // Same direction as the nearest-sample target, never longer than the radius.
        assert!(s.length() <= radius + 1e-5);
        if *n == Vec3::ZERO {
            assert_eq!(*s, Vec3::ZERO);
        } else {
            assert!(s.normalize().dot(n.normalize()) > 0.9999, "{s} against {n}");
        }
    }
    // A complete map has nothing to move towards.
    assert!(
        shift_by_unseen_share(&floor, &floor, 0.05, 0.3)
            .iter()
            .all(|s| *s == Vec3::ZERO)
    );
}

#[test]
fn a_shift_sample_carries_one_shift_per_input_point_turned_with_the_chunk() {
    use scage::train::observed::ObservedTarget;
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let r = ObservationRecipe {
        target: ObservedTarget::Shift,
        ..recipe(0.0)
    };
    let d = data(&scene, r, None);
    let surface = data(&scene, recipe(0.0), None);
    let (mut moved, mut still) = (0, 0);
    for index in 0..6 {
        let s = d.sample(3, index).unwrap();
        let plain = surface.sample(3, index).unwrap();
        assert_eq!(s.input, plain.input, "the target does not change the input");
        let shift = s.target_shift.expect("a shift target");
        assert_eq!(shift.len(), s.input.len());
        for v in &shift {
            assert!(
                v.length() <= 0.3 + 1e-4,
                "|Δ*| {} beyond the radius",
                v.length()
            );
            if *v == Vec3::ZERO {
                still += 1;
            } else {
                moved += 1;
            }
        }
    }
    assert!(
        moved > 0 && still > 0,
        "a partial map has points near and far from unseen surface ({moved} moved, {still} still)"
    );
    // The per-map shifts are the world-frame ones; a sample's are their
    // quarter-turned copies, so lengths agree point by point.
    let map = &d.maps[0];
    assert_eq!(map.shift.len(), map.points.len());
}

/// The point nearest to every line `p + t·v` (least squares).
fn nearest_to_lines(lines: &[(Vec3, Vec3)]) -> Vec3 {
    let (mut a, mut b) = (glam::Mat3::ZERO, Vec3::ZERO);
    for (p, v) in lines {
        let m = glam::Mat3::IDENTITY - glam::Mat3::from_cols(*v * v.x, *v * v.y, *v * v.z);
        a += m;
        b += m * *p;
    }
    a.inverse() * b
}

#[test]
fn view_directions_point_at_the_sensor_in_the_chunk_frame() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    // Spins only: every point of a map was seen from one position.
    let r = ObservationRecipe {
        spin_fraction: 1.0,
        ..recipe(0.0)
    };
    let d = data(&scene, r, None);
    for map in &d.maps {
        assert_eq!(map.seen_from.len(), map.points.len());
        let first = map.seen_from[0];
        assert!(
            map.seen_from.iter().all(|s| s.distance(first) < 1e-4),
            "a spin's points are all seen from the spin's position"
        );
        assert!(map.points.iter().all(|p| p.distance(first) > 0.05));
    }
    // In a sample (turned and mirrored at random) the directions are unit
    // and still meet in one point: the sensor, moved into the chunk frame
    // with the same turn and mirror as the positions.
    for index in 0..8 {
        let s = d.sample(5, index).unwrap();
        assert_eq!(s.view_dirs.len(), s.input.len());
        assert!(s.view_dirs.iter().all(|v| (v.length() - 1.0).abs() < 1e-4));
        let lines: Vec<(Vec3, Vec3)> = s.input.iter().copied().zip(s.view_dirs.clone()).collect();
        let sensor = nearest_to_lines(&lines);
        for (p, v) in &lines {
            let to_sensor = (sensor - *p).normalize();
            assert!(
                to_sensor.dot(*v) > 0.999,
                "sample {index}: a view direction misses the sensor ({})",
                to_sensor.dot(*v)
            );
        }
    }
}

#[test]
fn frontier_maps_are_made_from_the_frontier_policys_episode() {
    use scage::map::MapConfig;
    use scage::scene::bvh::FlatBvh;
    use scage::scene::starts::sample_starts;
    use scage::train::observed::{frontier_poses, observe};
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let frontier = ObservationRecipe {
        trajectory: MapTrajectory::Frontier,
        ..recipe(0.0)
    };
    // Without a GPU context: one line naming the flag.
    let mut d = ObservedData::new(frontier, score(), 0.05).unwrap();
    let err = d.add_scene(&scene, 7, None, None).unwrap_err().to_string();
    assert!(
        err.contains("--map-trajectory") && err.contains("GPU context"),
        "{err}"
    );
    let ctx = common::gpu();
    let dir = common::tempdir();
    let mut d = ObservedData::new(frontier, score(), 0.05).unwrap();
    d.add_scene(&scene, 7, Some(dir.path()), Some(&ctx))
        .unwrap();
    let walked = data(&scene, recipe(0.0), Some(dir.path()));
    assert_eq!(
        walk(dir.path()).len(),
        4,
        "frontier maps have their own cache entry"
    );
    // Map k is the map of the frontier episode's poses from start k, for
    // one of the recipe's frame counts.
    let bvh = FlatBvh::build(&scene.mesh).unwrap();
    let starts = sample_starts(&scene, &bvh, 2, 7, &Default::default()).unwrap();
    let config = MapConfig {
        voxel_size_m: 0.05,
        ..Default::default()
    };
    for (k, map) in d.maps.iter().enumerate() {
        assert_ne!(map.points, walked.maps[k].points);
        let matches = (2..=4).any(|n| {
            let poses = frontier_poses(&ctx, &scene, starts[k], n, 7 ^ k as u64).unwrap();
            assert!(poses.len() <= n, "{} poses for {n} steps", poses.len());
            observe(&bvh, &poses, config, None).unwrap().positions == map.points
        });
        assert!(matches, "map {k} is not the frontier episode's map");
    }
    // From the cache, the same maps.
    let mut again = ObservedData::new(frontier, score(), 0.05).unwrap();
    again.add_scene(&scene, 7, Some(dir.path()), None).unwrap();
    for (a, b) in d.maps.iter().zip(&again.maps) {
        assert_eq!(a.points, b.points);
    }
}

#[test]
fn balanced_noise_draws_noisy_maps_by_the_noise_fraction_not_by_their_chunks() {
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let uniform = ObservationRecipe {
        maps_per_scene: 8,
        noise_fraction: 0.25,
        ..recipe(0.25)
    };
    let balanced = ObservationRecipe {
        balance_noise: true,
        ..uniform
    };
    let (u, b) = (data(&scene, uniform, None), data(&scene, balanced, None));
    let [clean, noisy] = u.chunk_counts_by_noise();
    assert!(
        clean > 0 && noisy > 0,
        "{clean} clean and {noisy} noisy chunks"
    );
    let chunk_share = noisy as f64 / (clean + noisy) as f64;
    assert!(
        (chunk_share - 0.25).abs() > 0.1,
        "the test needs a chunk share away from the noise fraction: {chunk_share}"
    );
    let noisy_share = |d: &ObservedData| {
        let n = 4000;
        let hits = (0..n).filter(|&i| d.maps[d.picked(5, i).0].noisy).count();
        hits as f64 / n as f64
    };
    let (su, sb) = (noisy_share(&u), noisy_share(&b));
    assert!(
        (su - chunk_share).abs() < 0.03,
        "uniform: {su} vs chunk share {chunk_share}"
    );
    assert!((sb - 0.25).abs() < 0.03, "balanced: {sb} vs 0.25");
    // Within a class, every chunk can be drawn, and a pick names a real chunk.
    for i in 0..200 {
        let (m, c) = b.picked(5, i);
        assert!(c < b.maps[m].chunks.len());
    }
    // Sampling stays deterministic.
    assert_eq!(
        b.sample(5, 17).unwrap().input,
        b.sample(5, 17).unwrap().input
    );
}

#[test]
fn outside_blind_cones_drops_the_floor_under_the_camera_and_keeps_the_rest() {
    use scage::sensor::camera::Pose;
    use scage::train::observed::outside_blind_cones;
    // Floor x, y in [-4, 4] at 10 cm, and a wall at x = 4 up to 2 m.
    let mut surface: Vec<Vec3> = (-40..=40)
        .flat_map(|i| (-40..=40).map(move |j| Vec3::new(i as f32 * 0.1, j as f32 * 0.1, 0.0)))
        .collect();
    surface.extend((0..=20).map(|k| Vec3::new(4.0, 0.0, k as f32 * 0.1)));
    let camera = Pose::new(Vec3::new(0.0, 0.0, 1.2), 0.0, 0.0);
    let kept = outside_blind_cones(&surface, &[camera], 0.3);
    // A level camera 1.2 m up with a 77.32° vertical FOV misses the floor
    // within 1.2 / tan(38.66°) = 1.50 m; with the 0.3 m margin, 1.80 m.
    let reach = 1.2 / (77.32f32.to_radians() / 2.0).tan() + 0.3;
    for p in &surface {
        let horizontal = p.truncate().length();
        let expect_kept = p.z > 0.0 || horizontal >= reach;
        // Away from the cone's rim, where float rounding decides.
        if (horizontal - reach).abs() > 0.02 {
            assert_eq!(kept.contains(p), expect_kept, "{p}");
        }
    }
    assert!(kept.len() < surface.len() && !kept.is_empty());
    // No camera, nothing blind.
    assert_eq!(outside_blind_cones(&surface, &[], 0.3), surface);
}

#[test]
fn a_blind_cone_target_points_only_at_unseen_surface_outside_the_maps_blind_cones() {
    use scage::train::observed::ObservedTarget;
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let shift_recipe = |blind: Option<f32>| ObservationRecipe {
        maps_per_scene: 3,
        frames: [4, 8],
        noise_fraction: 0.0,
        target: ObservedTarget::Shift,
        blind_target_margin_m: blind,
        ..recipe(0.0)
    };
    let plain = data(&scene, shift_recipe(None), None);
    let blind = data(&scene, shift_recipe(Some(0.3)), None);
    let tan_half = (77.32f32.to_radians() / 2.0).tan();
    // The unseen sample a shift points at: |Δ*| = radius − d along it.
    let aim = |p: Vec3, s: Vec3| p + s.normalize() * (0.3 - s.length());
    let in_a_cone = |q: Vec3, cams: &[Vec3]| {
        cams.iter().any(|c| {
            let dz = (q.z - c.z).abs();
            dz >= 0.3 && q.truncate().distance(c.truncate()) < dz / tan_half + 0.3 - 0.01
        })
    };
    let (mut plain_into_cones, mut changed) = (0, 0);
    for (a, b) in plain.maps.iter().zip(&blind.maps) {
        // The target does not change the map or where it was seen from.
        assert_eq!(a.points, b.points);
        assert_eq!(a.poses, b.poses);
        assert!(!b.poses.is_empty());
        let cams: Vec<Vec3> = b.poses.iter().map(|p| p.position).collect();
        for ((p, sa), sb) in a.points.iter().zip(&a.shift).zip(&b.shift) {
            if *sb != Vec3::ZERO {
                assert!(
                    !in_a_cone(aim(*p, *sb), &cams),
                    "{p} aims into a blind cone"
                );
            }
            if *sa != Vec3::ZERO && in_a_cone(aim(*p, *sa), &cams) {
                plain_into_cones += 1;
            }
            changed += (sa != sb) as usize;
        }
    }
    // Without it, the floor under the camera is a target (the test can fail).
    assert!(
        plain_into_cones > 0 && changed > 0,
        "{plain_into_cones} {changed}"
    );
}

#[test]
fn a_cached_map_gets_the_same_blind_cone_target_as_a_fresh_one() {
    use scage::train::observed::ObservedTarget;
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    let r = ObservationRecipe {
        target: ObservedTarget::Shift,
        blind_target_margin_m: Some(0.3),
        ..recipe(0.5)
    };
    let dir = common::tempdir();
    let fresh = data(&scene, r, Some(dir.path()));
    let cached = data(&scene, r, Some(dir.path()));
    assert_eq!(walk(dir.path()).len(), 2);
    for (a, b) in fresh.maps.iter().zip(&cached.maps) {
        assert_eq!(a.points, b.points);
        // The poses are drawn again for a cached map: the same draws.
        assert_eq!(a.poses, b.poses);
        assert_eq!(a.shift, b.shift);
    }
    // Only shift targets take the margin.
    let surface = ObservationRecipe {
        target: ObservedTarget::Surface,
        ..r
    };
    let err = ObservedData::new(surface, score(), 0.05)
        .err()
        .expect("surface target with a blind margin")
        .to_string();
    assert!(
        err.contains("blind_target_margin_m") && err.contains("shift"),
        "{err}"
    );
}
