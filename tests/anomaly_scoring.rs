//! Anomaly scoring on P̃: chunks are training-shaped neighbourhoods whose
//! cores tile the points and that stay put where the map does not change; scores are
//! min-max normalised; the reuse rule skips exactly the unchanged chunks and
//! never changes their values.

mod common;

use burn::prelude::Device;
use glam::Vec3;
use scage::anomaly::backend::{NnBackend, choose_device};
use scage::anomaly::chunks::{
    AnomalyScorer, Chunking, Combine, Combiner, ScoreConfig, make_chunks, overlapping_chunks,
    smooth_over_neighbours, tiled_chunks,
};
use scage::map::SurfacePoint;

/// Surface samples of an axis-aligned box (floor, walls, no ceiling) on a `step` grid.
fn open_box(min: Vec3, size: Vec3, step: f32) -> Vec<Vec3> {
    let mut out = Vec::new();
    let n = (size / step).round().as_ivec3();
    for i in 0..=n.x {
        for j in 0..=n.y {
            out.push(min + Vec3::new(i as f32, j as f32, 0.0) * step);
        }
    }
    for k in 1..=n.z {
        for i in 0..=n.x {
            out.push(min + Vec3::new(i as f32 * step, 0.0, k as f32 * step));
            out.push(min + Vec3::new(i as f32 * step, size.y, k as f32 * step));
        }
        for j in 1..n.y {
            out.push(min + Vec3::new(0.0, j as f32 * step, k as f32 * step));
            out.push(min + Vec3::new(size.x, j as f32 * step, k as f32 * step));
        }
    }
    out
}

fn surface_points(positions: &[Vec3], voxel: f32) -> Vec<SurfacePoint> {
    positions
        .iter()
        .map(|p| SurfacePoint {
            voxel: (*p / voxel).floor().as_ivec3(),
            position: *p,
            seen_from: Vec3::new(1.0, 1.0, 1.2),
            count: 1,
        })
        .collect()
}

#[test]
fn chunk_cores_tile_the_points_and_context_is_the_nearest_other_points() {
    let pts = open_box(Vec3::ZERO, Vec3::new(3.0, 2.0, 1.5), 0.05);
    let chunks = tiled_chunks(&pts, 1024, 1.0);
    assert!(!chunks.is_empty());
    let mut cores = vec![0usize; pts.len()];
    for ch in &chunks {
        assert_eq!(ch.members.len(), 1024);
        assert!(
            ch.core >= 1 && ch.core <= 512,
            "a core holds at most half a chunk: {}",
            ch.core
        );
        assert!(ch.core_members().contains(&ch.center));
        let mut sorted = ch.members.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), ch.members.len(), "members are distinct");
        // The context is a true nearest-neighbour set of the centre among
        // the points outside the core.
        let c = pts[ch.center];
        let far = ch.members[ch.core..]
            .iter()
            .map(|&m| pts[m].distance(c))
            .fold(0.0, f32::max);
        let inside: std::collections::HashSet<usize> = ch.members.iter().copied().collect();
        let nearest_outside = (0..pts.len())
            .filter(|i| !inside.contains(i))
            .map(|i| pts[i].distance(c))
            .fold(f32::INFINITY, f32::min);
        assert!(
            nearest_outside >= far - 1e-6,
            "outside {nearest_outside} < farthest context member {far}"
        );
        for &m in ch.core_members() {
            cores[m] += 1;
        }
    }
    assert!(
        cores.iter().all(|&k| k == 1),
        "every point is in exactly one core"
    );
    // Sibling octants are merged: far fewer chunks than leaves of 64 points.
    assert!(
        chunks.len() <= 4 * pts.len().div_ceil(1024),
        "{} chunks for {} points",
        chunks.len(),
        pts.len()
    );
    let again = tiled_chunks(&pts, 1024, 1.0);
    assert_eq!(
        chunks
            .iter()
            .map(|c| (c.tile, c.center, c.core, c.members.clone()))
            .collect::<Vec<_>>(),
        again
            .iter()
            .map(|c| (c.tile, c.center, c.core, c.members.clone()))
            .collect::<Vec<_>>()
    );
    // Fewer points than a chunk: each chunk holds every point within reach
    // (2 cells of its centre).
    let few = &pts[..300];
    for ch in tiled_chunks(few, 1024, 1.0) {
        let reach = (0..few.len())
            .filter(|&i| few[i].distance_squared(few[ch.center]) <= 4.0)
            .count();
        assert_eq!(ch.members.len(), reach);
    }
    // A small region 15 m away gets chunks of its own: none bridges the gap.
    let far_box = open_box(Vec3::new(15.0, 0.0, 0.0), Vec3::splat(0.5), 0.05);
    let both = [pts.clone(), far_box].concat();
    for ch in tiled_chunks(&both, 1024, 1.0) {
        let c = both[ch.center];
        let far = ch
            .members
            .iter()
            .map(|&m| both[m].distance(c))
            .fold(0.0, f32::max);
        assert!(
            far <= 2.0 + 1e-5,
            "a chunk reaches {far} m from its centre (cap 2 cells)"
        );
    }
}

#[test]
fn chunks_cover_every_point_with_nearest_neighbour_sets() {
    let pts = open_box(Vec3::ZERO, Vec3::new(3.0, 2.0, 1.5), 0.05);
    let chunks = overlapping_chunks(&pts, 1024, 1.0, 0.5);
    assert!(!chunks.is_empty());
    let mut member = vec![false; pts.len()];
    for ch in &chunks {
        assert_eq!(ch.members.len(), 1024);
        assert_eq!(
            pts[ch.members[0]], pts[ch.center],
            "the centre is its own nearest neighbour"
        );
        let mut sorted = ch.members.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), ch.members.len(), "members are distinct");
        // A true kNN set: no outside point is nearer than the farthest member.
        let c = pts[ch.center];
        let far = ch
            .members
            .iter()
            .map(|&m| pts[m].distance(c))
            .fold(0.0, f32::max);
        let inside: std::collections::HashSet<usize> = ch.members.iter().copied().collect();
        let nearest_outside = (0..pts.len())
            .filter(|i| !inside.contains(i))
            .map(|i| pts[i].distance(c))
            .fold(f32::INFINITY, f32::min);
        assert!(
            nearest_outside >= far - 1e-6,
            "outside {nearest_outside} < farthest member {far}"
        );
        for &m in &ch.members {
            member[m] = true;
        }
    }
    assert!(member.iter().all(|&m| m), "every point is in some chunk");
    // Far fewer chunks than a chunk per point, and deterministic.
    assert!(
        chunks.len() <= 4 * pts.len().div_ceil(1024),
        "{} chunks for {} points",
        chunks.len(),
        pts.len()
    );
    let again = overlapping_chunks(&pts, 1024, 1.0, 0.5);
    assert_eq!(
        chunks
            .iter()
            .map(|c| (c.center, c.members.clone()))
            .collect::<Vec<_>>(),
        again
            .iter()
            .map(|c| (c.center, c.members.clone()))
            .collect::<Vec<_>>()
    );
    // Fewer points than a chunk: one chunk of everything.
    let few = &pts[..300];
    let one = overlapping_chunks(few, 1024, 1.0, 0.5);
    assert_eq!(one.len(), 1);
    assert_eq!(one[0].members.len(), 300);
    // A small region 15 m away gets chunks of its own: none bridges the gap.
    let far_box = open_box(Vec3::new(15.0, 0.0, 0.0), Vec3::splat(0.5), 0.05);
    let both = [pts.clone(), far_box].concat();
    for ch in overlapping_chunks(&both, 1024, 1.0, 0.5) {
        let c = both[ch.center];
        let far = ch
            .members
            .iter()
            .map(|&m| both[m].distance(c))
            .fold(0.0, f32::max);
        assert!(
            far <= 2.0 + 1e-5,
            "a chunk reaches {far} m from its centre (cap 2 cells)"
        );
    }
}

#[test]
fn chunks_of_an_unchanged_region_survive_growth_elsewhere() {
    let a = open_box(Vec3::ZERO, Vec3::new(3.0, 2.0, 1.5), 0.05);
    let b_small = open_box(Vec3::new(20.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0), 0.05);
    let b_large = open_box(Vec3::new(20.0, 0.0, 0.0), Vec3::new(2.5, 2.0, 1.0), 0.05);
    let in_a = |chunks: &[scage::anomaly::chunks::Chunk]| {
        chunks
            .iter()
            .filter(|c| c.center < a.len())
            .map(|c| (c.tile, c.center, c.members.clone()))
            .collect::<Vec<_>>()
    };
    for chunking in [Chunking::Overlapping, Chunking::Tiled] {
        let config = ScoreConfig {
            chunk_points: 1024,
            cell_m: 1.0,
            chunking,
            ..Default::default()
        };
        let before = make_chunks(&[a.clone(), b_small.clone()].concat(), &config);
        let after = make_chunks(&[a.clone(), b_large.clone()].concat(), &config);
        assert!(!in_a(&before).is_empty());
        assert_eq!(in_a(&before), in_a(&after), "{chunking:?}");
    }
}

/// Bitwise-equal value lists; on failure says how many differ, not all values.
/// The shipped weights on flex, and P̃ of a 2 × 1.5 × 1 m open box at their voxel size.
fn shipped_model_and_box() -> (
    scage::anomaly::backend::ModelDevice,
    scage::anomaly::delta_net::DeltaNet,
    scage::anomaly::weights::ModelMeta,
    Vec<SurfacePoint>,
) {
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&Device::flex()).unwrap();
    let voxel = meta.data.voxel_m;
    let pts = surface_points(
        &open_box(Vec3::ZERO, Vec3::new(2.0, 1.5, 1.0), voxel),
        voxel,
    );
    (md, model, meta, pts)
}

fn assert_same(got: &[f32], want: &[f32], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let differ: Vec<usize> = (0..got.len())
        .filter(|&i| got[i].to_bits() != want[i].to_bits())
        .collect();
    assert!(
        differ.is_empty(),
        "{what}: {} of {} values differ (first at {}: {} vs {})",
        differ.len(),
        got.len(),
        differ[0],
        got[differ[0]],
        want[differ[0]]
    );
}

#[test]
fn scores_are_normalised_and_unchanged_chunks_are_reused_exactly() {
    for chunking in [Chunking::Overlapping, Chunking::Tiled] {
        normalised_and_reused_exactly(chunking);
    }
}

fn normalised_and_reused_exactly(chunking: Chunking) {
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&Device::flex()).unwrap();
    let voxel = meta.data.voxel_m;
    let config = ScoreConfig {
        chunk_points: 2048,
        chunking,
        ..Default::default()
    };
    let mut scorer = AnomalyScorer::new(model, meta, md, config);

    let a = open_box(Vec3::ZERO, Vec3::new(2.0, 1.5, 1.0), voxel);
    let first = scorer.score(&surface_points(&a, voxel)).unwrap();
    assert_eq!(first.score.len(), a.len());
    assert_eq!(first.chunks_run, first.chunks);
    assert!(first.raw.iter().all(|r| r.is_finite() && *r >= 0.0));
    let (lo, hi) = first
        .score
        .iter()
        .fold((f32::MAX, f32::MIN), |(l, h), s| (l.min(*s), h.max(*s)));
    assert!(lo == 0.0 && hi == 1.0, "min-max normalised: [{lo}, {hi}]");
    assert!(
        first.raw.iter().any(|r| *r > 0.0),
        "the trained model predicts non-zero shifts"
    );

    // Same map again: every chunk reused, identical values.
    let second = scorer.score(&surface_points(&a, voxel)).unwrap();
    assert_eq!(second.chunks_run, 0);
    assert_eq!(second.chunks_reused, second.chunks);
    assert_same(&second.raw, &first.raw, "second call");

    // A far region appears: only its chunks run; the old region keeps its values.
    let b = open_box(Vec3::new(15.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0), voxel);
    let third = scorer
        .score(&surface_points(&[a.clone(), b].concat(), voxel))
        .unwrap();
    assert!(third.chunks_run > 0 && third.chunks_run < third.chunks);
    assert_eq!(third.chunks_reused, first.chunks);
    assert_same(&third.raw[..a.len()], &first.raw, "old region after growth");

    // Without the cache the same values come out (reuse is lossless here).
    scorer.reset();
    let fresh = scorer.score(&surface_points(&a, voxel)).unwrap();
    assert_eq!(fresh.chunks_run, fresh.chunks);
    assert_same(&fresh.raw, &first.raw, "without the cache");
}

#[test]
fn parallel_network_calls_give_the_same_scores_as_one_at_a_time() {
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&Device::flex()).unwrap();
    let voxel = meta.data.voxel_m;
    // Small chunks, one per call: several calls, so two threads share them.
    let config = |parallel_calls| ScoreConfig {
        chunk_points: 512,
        batch: 1,
        parallel_calls,
        ..Default::default()
    };
    let pts = surface_points(
        &open_box(Vec3::ZERO, Vec3::new(2.0, 1.5, 1.0), voxel),
        voxel,
    );
    let mut serial = AnomalyScorer::new(model.clone(), meta.clone(), md, config(1));
    let one = serial.score(&pts).unwrap();
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let mut parallel = AnomalyScorer::new(model, meta, md, config(3));
    let three = parallel.score(&pts).unwrap();
    assert!(one.chunks_run >= 4, "{} chunks", one.chunks_run);
    assert_eq!(three.chunks_run, one.chunks_run);
    assert_same(&three.raw, &one.raw, "three calls at once");
}

#[test]
fn smoothing_lowers_a_lone_spike_below_a_coherent_patch() {
    // A 1 m × 1 m wall at 5 cm spacing, |Δ| 0.01 m, with one point at
    // 0.3 m (a noise speckle) and a 25 cm patch at 0.1 m (missing geometry).
    let positions: Vec<Vec3> = (0..20)
        .flat_map(|i| (0..20).map(move |j| Vec3::new(0.05 * i as f32, 0.05 * j as f32, 0.0)))
        .collect();
    let spike = 3 * 20 + 3;
    let in_patch = |p: Vec3| p.x > 0.69 && p.y > 0.69;
    let raw: Vec<f32> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i == spike {
                0.3
            } else if in_patch(*p) {
                0.1
            } else {
                0.01
            }
        })
        .collect();
    let s = smooth_over_neighbours(&positions, &raw, 0.11);
    assert_eq!(s.len(), raw.len());
    // Unsmoothed the spike is the largest; smoothed the patch's interior is.
    let interior = positions
        .iter()
        .position(|p| (p.x - 0.85).abs() < 0.01 && (p.y - 0.85).abs() < 0.01)
        .unwrap();
    assert!(raw[spike] > raw[interior]);
    assert!(s[interior] > s[spike], "{} vs {}", s[interior], s[spike]);
    // A constant field stays constant; the mean is over the ball (13 points here).
    let flat = smooth_over_neighbours(&positions, &vec![0.2; positions.len()], 0.11);
    assert!(flat.iter().all(|v| (v - 0.2).abs() < 1e-6));
    let expected = (12.0 * 0.01 + 0.3) / 13.0;
    assert!((s[spike] - expected).abs() < 1e-6, "{}", s[spike]);
}

/// Test-time augmentation: one frame is the plain score; eight frames
/// average |Δ| over the quarter turns and mirrors, a different, finite
/// score; outside 1..=8 is an error naming the field.
#[test]
fn augmented_scoring_averages_frames_and_checks_its_count() {
    let (md, model, meta, pts) = shipped_model_and_box();
    let score = |augmentations: usize| {
        let config = ScoreConfig {
            chunk_points: 1024,
            augmentations,
            ..Default::default()
        };
        AnomalyScorer::new(model.clone(), meta.clone(), md.clone(), config).score(&pts)
    };
    let plain = score(1).unwrap();
    let default = AnomalyScorer::new(
        model.clone(),
        meta.clone(),
        md.clone(),
        ScoreConfig {
            chunk_points: 1024,
            ..Default::default()
        },
    )
    .score(&pts)
    .unwrap();
    assert_same(&plain.raw, &default.raw, "one augmentation is the default");
    let eight = score(8).unwrap();
    assert_eq!(eight.raw.len(), plain.raw.len());
    assert!(eight.raw.iter().all(|r| r.is_finite() && *r >= 0.0));
    let changed = eight
        .raw
        .iter()
        .zip(&plain.raw)
        .filter(|(a, b)| (*a - *b).abs() > 1e-5)
        .count();
    assert!(
        changed > plain.raw.len() / 2,
        "{changed} of {} changed",
        plain.raw.len()
    );
    for bad in [0, 9] {
        let e = score(bad).unwrap_err().to_string();
        assert!(e.contains("score.augmentations"), "{e}");
    }
}

/// The three rules on values set by hand: max is the largest, interior the
/// value at the smallest depth (ties: the largest), weighted the mean with
/// weights 1 − depth; none depends on the order chunks are added in.
#[test]
fn chunk_values_combine_by_max_depth_or_weight_in_any_order() {
    // Point 0: 0.2 at depth 0.9 (a chunk edge), 0.05 at depth 0.1.
    // Point 1: 0.1 and 0.3 at the same depth 0.4. Point 2: in no chunk.
    let entries = [(0, 0.2, 0.9), (1, 0.1, 0.4), (0, 0.05, 0.1), (1, 0.3, 0.4)];
    let combine = |rule: Combine, reversed: bool| {
        let mut c = Combiner::new(rule, 3);
        let mut order: Vec<_> = entries.to_vec();
        if reversed {
            order.reverse();
        }
        for (m, raw, depth) in order {
            c.add(m, raw, depth);
        }
        c.finish()
    };
    for reversed in [false, true] {
        assert_eq!(combine(Combine::Max, reversed), vec![0.2, 0.3, 0.0]);
        assert_eq!(combine(Combine::Interior, reversed), vec![0.05, 0.3, 0.0]);
        let w = combine(Combine::Weighted, reversed);
        let want0 = (0.1 * 0.2 + 0.9 * 0.05) / (0.1 + 0.9);
        assert!((w[0] - want0).abs() < 1e-6, "{} vs {want0}", w[0]);
        assert!((w[1] - 0.2).abs() < 1e-6, "{}", w[1]);
        assert_eq!(w[2], 0.0);
    }
}

/// On a real map of overlapping chunks, interior and weighted values are
/// each some combination of the same per-chunk |Δ| as max: never above it,
/// below it where an edge value won (seams), and reused exactly on a
/// second call.
#[test]
fn interior_and_weighted_combination_stay_below_the_largest_and_reuse_exactly() {
    let (md, model, meta, pts) = shipped_model_and_box();
    let scorer = |combine| {
        let config = ScoreConfig {
            chunk_points: 512,
            combine,
            ..Default::default()
        };
        AnomalyScorer::new(model.clone(), meta.clone(), md.clone(), config)
    };
    let max = scorer(Combine::Max).score(&pts).unwrap();
    assert!(max.chunks >= 4, "{} chunks", max.chunks);
    for rule in [Combine::Interior, Combine::Weighted] {
        let mut s = scorer(rule);
        let got = s.score(&pts).unwrap();
        assert_eq!(got.raw.len(), max.raw.len());
        assert!(
            got.raw
                .iter()
                .zip(&max.raw)
                .all(|(g, m)| g.is_finite() && *g >= 0.0 && *g <= m + 1e-6),
            "{rule:?} is never above the largest |Δ|"
        );
        let lower = got
            .raw
            .iter()
            .zip(&max.raw)
            .filter(|(g, m)| **g < **m - 1e-4)
            .count();
        assert!(
            lower > max.raw.len() / 20,
            "{rule:?}: only {lower} of {} points lower than max",
            max.raw.len()
        );
        let again = s.score(&pts).unwrap();
        assert_eq!(again.chunks_run, 0);
        assert_same(&again.raw, &got.raw, "second call");
    }
}

/// An ensemble averages the networks' |Δ| per chunk member: the shipped
/// network paired with itself scores exactly as alone; paired with another
/// network of its architecture, on tiled chunks (one chunk per point) each
/// point's |Δ| is the mean of the two networks' own, and a second call
/// reuses every chunk with the same values.
#[test]
fn an_ensemble_averages_its_networks_and_reuses_exactly() {
    let (md, model, meta, pts) = shipped_model_and_box();
    let other = meta.model.init_seeded(7, &Device::flex());
    let config = |chunking| ScoreConfig {
        chunk_points: 512,
        chunking,
        ..Default::default()
    };
    let scorer = |net: &scage::anomaly::delta_net::DeltaNet, chunking| {
        AnomalyScorer::new(net.clone(), meta.clone(), md.clone(), config(chunking))
    };
    let alone = scorer(&model, Chunking::Overlapping).score(&pts).unwrap();
    let mut twice = scorer(&model, Chunking::Overlapping).with_ensemble(vec![model.clone()]);
    assert_eq!(twice.networks(), 2);
    assert_same(
        &twice.score(&pts).unwrap().raw,
        &alone.raw,
        "a network paired with itself",
    );

    let a = scorer(&model, Chunking::Tiled).score(&pts).unwrap();
    let b = scorer(&other, Chunking::Tiled).score(&pts).unwrap();
    let mut pair = scorer(&model, Chunking::Tiled).with_ensemble(vec![other.clone()]);
    let ens = pair.score(&pts).unwrap();
    let mean: Vec<f32> = a
        .raw
        .iter()
        .zip(&b.raw)
        .map(|(x, y)| (x + y) / 2.0)
        .collect();
    assert_same(
        &ens.raw,
        &mean,
        "the pair's |Δ| is the mean of its networks'",
    );
    let differ = a.raw.iter().zip(&b.raw).filter(|(x, y)| x != y).count();
    assert!(
        differ > a.raw.len() / 2,
        "the networks differ on {differ} points"
    );
    let again = pair.score(&pts).unwrap();
    assert_eq!(again.chunks_run, 0);
    assert_same(&again.raw, &ens.raw, "second call");
}

/// `--ensemble-weights` takes networks of the first one's architecture
/// only, naming the file it refuses; an ensemble drops the calibration,
/// which belongs to one network.
#[test]
fn ensemble_weights_of_another_architecture_are_refused_by_name() {
    use scage::policy::registry::LoadedModel;
    let dir = common::tempdir();
    let (small, small_cfg) = common::small_model_on_flex();
    let shipped = LoadedModel::load(None, NnBackend::Flex, None).unwrap();
    assert!(shipped.meta.complete_q99_m.is_some());
    let small_path = dir.path().join("small.bpk");
    let small_meta = scage::anomaly::weights::ModelMeta {
        model: small_cfg,
        ..shipped.meta.clone()
    };
    scage::anomaly::weights::save(&small, &small_meta, &small_path).unwrap();
    let e = LoadedModel::load(None, NnBackend::Flex, None)
        .unwrap()
        .with_ensemble_files(std::slice::from_ref(&small_path))
        .err()
        .expect("another architecture is refused")
        .to_string();
    assert!(
        e.contains("--ensemble-weights") && e.contains("small.bpk"),
        "{e}"
    );

    let same_path = dir.path().join("same.bpk");
    scage::anomaly::weights::save(&shipped.model, &shipped.meta, &same_path).unwrap();
    let pair = LoadedModel::load(None, NnBackend::Flex, None)
        .unwrap()
        .with_ensemble_files(&[same_path])
        .unwrap();
    assert_eq!(pair.ensemble.len(), 1);
    assert_eq!(pair.meta.complete_q99_m, None);
    assert_eq!(pair.scorer(ScoreConfig::default()).networks(), 2);
}
