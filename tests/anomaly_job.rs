//! `scage anomalies` end to end on the tiny procedural scene: the evaluation
//! reports every detector's AUROC on the same labels, and `--noise` builds
//! the partial map from noisy depth (its P̃ lies farther from the true
//! surface) while the labels stay those of the clean ground truth.

mod common;

use scage::anomaly::backend::{NnBackend, choose_device};
use scage::anomaly::chunks::{AnomalyScorer, ScoreConfig};
use scage::jobs::anomalies::{AnomalyJob, AnomalySummary, anomalies};
use scage::map::MapConfig;
use scage::scene::Scene;
use scage::sensor::camera::Intrinsics;
use scage::sim::noise::DepthNoise;

/// An evaluated `spin`-view anomaly job at `size_px`² pixels writing to `out`.
fn spin_job(
    spin: usize,
    size_px: u32,
    out: &std::path::Path,
    noise: Option<(DepthNoise, u64)>,
    seed: u64,
) -> AnomalyJob {
    AnomalyJob {
        poses: Vec::new(),
        spin,
        intrinsics: Intrinsics::from_fov(size_px, size_px, 77.32f32.to_radians(), 5.0),
        map: MapConfig::default(),
        score: ScoreConfig::default(),
        surface: Default::default(),
        out_dir: out.to_path_buf(),
        evaluate: true,
        pca_level: None,
        noise,
        seed,
    }
}

/// The embedded default model on Burn flex, scoring as `score` says.
fn default_scorer(score: ScoreConfig) -> AnomalyScorer {
    let device = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&device.device).unwrap();
    AnomalyScorer::new(model, meta, device, score)
}

fn run(noise: Option<(DepthNoise, u64)>, out: &std::path::Path) -> AnomalySummary {
    run_scored(noise, out, ScoreConfig::default())
}

fn run_scored(
    noise: Option<(DepthNoise, u64)>,
    out: &std::path::Path,
    score: ScoreConfig,
) -> AnomalySummary {
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let mut scorer = default_scorer(score);
    let job = spin_job(2, 160, out, noise, 3);
    let summary = anomalies(&ctx, &scene, &mut scorer, &job).unwrap();
    for file in [
        "anomaly.ply",
        "anomaly_view_000.png",
        "evaluation.ply",
        "evaluation_view_000.png",
        "evaluation_points.csv",
        "scores.json",
    ] {
        assert!(out.join(file).exists(), "{file}");
    }
    summary
}

/// The evaluation picture flags the highest scores, as many as there are
/// positives (ties: the earlier point), and colours each point by outcome;
/// a missed positive that is so only through surface behind it has its own
/// colour.
#[test]
fn outcome_colours_flag_as_many_top_scores_as_there_are_positives() {
    use scage::jobs::anomalies::{
        FALSE_ALARM, FOUND, MISSED, MISSED_BEHIND, QUIET, outcome_colors,
    };
    let score = [0.9, 0.1, 0.8, 0.3, 0.5, 0.2];
    let labels = [true, false, false, true, false, true];
    let behind = [false, false, false, false, false, true];
    assert_eq!(
        outcome_colors(&score, &labels, &behind),
        vec![
            FOUND,
            QUIET,
            FALSE_ALARM,
            MISSED,
            FALSE_ALARM,
            MISSED_BEHIND
        ]
    );
    assert_eq!(
        outcome_colors(&[0.5, 0.5], &[false, true], &[false; 2]),
        vec![FALSE_ALARM, MISSED]
    );
    assert_eq!(
        outcome_colors(&[0.2, 0.7], &[false, false], &[false; 2]),
        vec![QUIET; 2]
    );
}

/// A positive is "behind" when its nearest unseen surface lies more than
/// 3 cm on the far side of the point from where it was seen (the far face
/// of a thin wall); unseen surface beside it or in front, or a negative,
/// is not.
#[test]
fn behind_surface_positives_are_those_whose_unseen_surface_is_on_the_far_side() {
    use glam::{IVec3, Vec3};
    use scage::jobs::anomalies::behind_surface;
    use scage::map::SurfacePoint;
    // A wall point at x = 0 seen from x = −2: "behind" is +x.
    let p = SurfacePoint {
        voxel: IVec3::ZERO,
        position: Vec3::ZERO,
        seen_from: Vec3::new(-2.0, 0.0, 0.0),
        count: 1,
    };
    let near = |q: Vec3| Some((q.length_squared(), q));
    let nearest = [
        near(Vec3::new(0.1, 0.0, 0.0)),   // the far face of a 10 cm wall
        near(Vec3::new(0.02, 0.1, 0.0)),  // beside, 2 cm behind the plane
        near(Vec3::new(-0.05, 0.0, 0.1)), // in front
        near(Vec3::new(0.1, 0.0, 0.0)),   // behind, but a negative
        None,
    ];
    let labels = [true, true, true, false, false];
    assert_eq!(
        behind_surface(&[p; 5], &labels, &nearest),
        vec![true, false, false, false, false]
    );
}

/// `evaluation_points.csv` has one row per P̃ point, and its columns give
/// back the report: the positives' and the behind positives' counts, and
/// each detector's AUROC computed again from the written values.
fn check_points_csv(summary: &AnomalySummary, dir: &std::path::Path) {
    use scage::jobs::anomalies::{EVALUATION_POINTS_HEADER, auroc};
    let a = summary.auroc.expect("evaluated");
    let text = std::fs::read_to_string(dir.join("evaluation_points.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(EVALUATION_POINTS_HEADER));
    let rows: Vec<Vec<f32>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), summary.points);
    assert!(rows.iter().all(|r| r.len() == 9));
    let labels: Vec<bool> = rows.iter().map(|r| r[7] == 1.0).collect();
    let behind = rows.iter().filter(|r| r[8] == 1.0).count();
    assert_eq!(labels.iter().filter(|l| **l).count(), a.positives);
    assert_eq!(behind, a.positives_behind_surface);
    let column = |c: usize| -> Vec<f32> { rows.iter().map(|r| r[c]).collect() };
    assert_eq!(auroc(&column(3), &labels), a.delta_net);
    assert_eq!(auroc(&column(5), &labels), a.unknown_neighbourhood);
    assert_eq!(auroc(&column(6), &labels), a.sparsity);
    assert!(column(4).iter().all(|d| *d >= 0.0), "|Δ| in metres");
}

#[test]
fn anomaly_evaluation_runs_on_clean_and_noisy_depth() {
    let (clean_dir, noisy_dir) = (common::tempdir(), common::tempdir());
    let clean = run(None, clean_dir.path());
    let noisy = run(Some((DepthNoise::default(), 3)), noisy_dir.path());
    assert!(!clean.noisy_depth && noisy.noisy_depth);
    for s in [&clean, &noisy] {
        let a = s.auroc.expect("evaluated");
        assert!(a.positives > 0 && a.negatives > 0, "{a:?}");
        let ap = a.average_precision;
        for v in [a.delta_net, a.sparsity, a.unknown_neighbourhood] {
            assert!((0.0..=1.0).contains(&v), "{a:?}");
        }
        for v in [ap.delta_net, ap.sparsity, ap.unknown_neighbourhood] {
            assert!((0.0..=1.0).contains(&v), "{a:?}");
        }
        assert!(a.positives_behind_surface < a.positives, "{a:?}");
        let wb = a.without_behind;
        for v in [wb.delta_net, wb.sparsity, wb.unknown_neighbourhood] {
            assert!((0.0..=1.0).contains(&v), "{a:?}");
        }
    }
    for (s, dir) in [(&clean, clean_dir.path()), (&noisy, noisy_dir.path())] {
        check_points_csv(s, dir);
    }
    assert!(
        clean.auroc.unwrap().smoothed.is_none(),
        "no smoothing asked for"
    );
    let d_clean = clean.auroc.unwrap().map_to_surface_mean_m;
    let d_noisy = noisy.auroc.unwrap().map_to_surface_mean_m;
    assert!(d_clean < 0.03, "clean P̃ lies on the surface: {d_clean} m");
    assert!(
        d_noisy > 1.5 * d_clean && d_noisy > 0.01,
        "noisy P̃ leaves it: {d_noisy} m vs {d_clean} m"
    );
}

/// The labels' free-space rule is written beside them when it is not the
/// default; under a ceiling everywhere it changes no label.
#[test]
fn the_evaluation_records_an_under_roof_ground_truth() {
    let ctx = common::gpu();
    let mut scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let mut scorer = default_scorer(ScoreConfig::default());
    let (flood_dir, roof_dir) = (common::tempdir(), common::tempdir());
    let flood = anomalies(
        &ctx,
        &scene,
        &mut scorer,
        &spin_job(2, 160, flood_dir.path(), None, 3),
    );
    scene.free_space = scage::scene::FreeSpaceRule::UnderRoof;
    let roofed = anomalies(
        &ctx,
        &scene,
        &mut scorer,
        &spin_job(2, 160, roof_dir.path(), None, 3),
    );
    let (flood, roofed) = (
        flood.unwrap().auroc.unwrap(),
        roofed.unwrap().auroc.unwrap(),
    );
    let written = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("scores.json")).unwrap()).unwrap()
    };
    assert!(
        written(flood_dir.path())["auroc"]
            .get("free_space")
            .is_none()
    );
    assert_eq!(
        written(roof_dir.path())["auroc"]["free_space"],
        "under-roof"
    );
    assert_eq!(
        (flood.positives, flood.delta_net),
        (roofed.positives, roofed.delta_net)
    );
}

#[test]
fn average_precision_matches_hand_computed_rankings() {
    use scage::jobs::anomalies::average_precision;
    // Ranked positives at 1, 3: (1/1 + 2/3) / 2.
    let labels = [true, false, true, false];
    let got = average_precision(&[0.9, 0.8, 0.7, 0.1], &labels);
    assert!((got - (1.0 + 2.0 / 3.0) / 2.0).abs() < 1e-12, "{got}");
    // A perfect ranking scores 1, an inverted one the lowest possible.
    assert_eq!(average_precision(&[4.0, 1.0, 3.0, 2.0], &labels), 1.0);
    let worst = average_precision(&[1.0, 4.0, 2.0, 3.0], &labels);
    assert!(
        (worst - (1.0 / 3.0 + 2.0 / 4.0) / 2.0).abs() < 1e-12,
        "{worst}"
    );
    // One tie over everything: precision is the positives' share.
    assert_eq!(average_precision(&[1.0; 4], &labels), 0.5);
    assert!(average_precision(&[1.0, 2.0], &[false, false]).is_nan());
}

#[test]
fn calibrated_normalisation_divides_by_twice_the_complete_quantile_and_needs_it() {
    use scage::anomaly::chunks::{Normalisation, normalise};
    let raw = [0.0, 0.01, 0.02, 0.05];
    let s = normalise(&raw, Normalisation::Calibrated, Some(0.01)).unwrap();
    assert_eq!(s, vec![0.0, 0.5, 1.0, 1.0]);
    let mm = normalise(&raw, Normalisation::MinMax, None).unwrap();
    for (got, want) in mm.iter().zip([0.0, 0.2, 0.4, 1.0]) {
        assert!((got - want).abs() < 1e-6, "{mm:?}");
    }
    for bad in [None, Some(0.0), Some(f32::NAN)] {
        let err = normalise(&raw, Normalisation::Calibrated, bad)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("complete_q99_m") && err.contains("scage calibrate"),
            "{err}"
        );
    }
}

#[test]
fn calibration_leaves_about_one_percent_of_a_complete_apartment_above_tau() {
    use scage::anomaly::chunks::{AnomalyScorer, Normalisation, ScoreConfig};
    use scage::train::calibrate::{as_surface, complete_q99, quantile};
    let device = choose_device(None, NnBackend::Flex).unwrap();
    let (model, mut meta) = scage::anomaly::default_weights::load(&device.device).unwrap();
    let q = complete_q99(&model, &meta, &device, 1).unwrap();
    assert!(q.is_finite() && q > 0.0, "{q}");
    assert_eq!(quantile(&mut [3.0, 1.0, 2.0], 0.5), 2.0);
    // The same complete apartment scored the calibrated way: the points
    // above τ = 0.5 are those above the 99th percentile.
    let data = scage::train::data::TrainingData::procedural(1, meta.data).unwrap();
    let points = as_surface(&data.clouds[0].points, meta.data.voxel_m);
    meta.complete_q99_m = Some(q);
    let config = ScoreConfig {
        normalisation: Normalisation::Calibrated,
        ..Default::default()
    };
    let s = AnomalyScorer::new(model, meta, device, config)
        .score(&points)
        .unwrap();
    let above = s.score.iter().filter(|v| **v > 0.5).count() as f64 / s.score.len() as f64;
    assert!(above > 0.0 && above <= 0.011, "{above}");
}

/// The embedded default model (`assets/delta_net_fast_shift`, issue 13's
/// "shipped model") on one held-out apartment (seed 30000, reserved for the
/// prior's evaluation, never trained or tuned on): its score finds the
/// unseen surface better than local sparsity and the unknown neighbourhood,
/// as the held-out table in docs/benchmarks.md says it does on all 30 maps.
#[test]
fn the_default_model_beats_both_non_learned_scores_on_a_held_out_map() {
    let ctx = common::gpu();
    let scene = Scene::load("proc:seed=30000", &Default::default()).unwrap();
    let device = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&device.device).unwrap();
    assert!(
        meta.complete_q99_m.is_some(),
        "the default carries its calibration"
    );
    let mut scorer = AnomalyScorer::new(model, meta, device, ScoreConfig::default());
    let out = common::tempdir();
    let job = spin_job(4, 240, out.path(), None, 0);
    let a = anomalies(&ctx, &scene, &mut scorer, &job)
        .unwrap()
        .auroc
        .expect("evaluated");
    eprintln!("{a:?}");
    assert!(a.positives > 100 && a.negatives > 100, "{a:?}");
    assert!(
        a.delta_net > a.sparsity + 0.05 && a.delta_net > a.unknown_neighbourhood + 0.05,
        "{a:?}"
    );
}

/// With a smoothing radius the evaluation also reports the two non-learned
/// scores smoothed the same way, beside the smoothed prior's AUROC, and the
/// smoothing changes the prior's ranking.
#[test]
fn a_smoothed_score_is_evaluated_beside_smoothed_baselines() {
    let (plain_dir, smooth_dir) = (common::tempdir(), common::tempdir());
    let plain = run(None, plain_dir.path()).auroc.unwrap();
    let score = ScoreConfig {
        smooth_radius_m: Some(0.15),
        ..Default::default()
    };
    let a = run_scored(None, smooth_dir.path(), score).auroc.unwrap();
    let s = a.smoothed.expect("smoothed baselines reported");
    assert_eq!(s.delta_net, a.delta_net);
    assert_ne!(
        a.delta_net, plain.delta_net,
        "smoothing reorders the points"
    );
    assert_eq!(
        (a.sparsity, a.unknown_neighbourhood),
        (plain.sparsity, plain.unknown_neighbourhood)
    );
    for v in [s.sparsity, s.unknown_neighbourhood] {
        assert!((0.0..=1.0).contains(&v) && v != 0.5, "{a:?}");
    }
    assert_ne!(s.sparsity, a.sparsity, "{a:?}");
}

/// `--pca-level` writes the encoder features' principal components as
/// images of the same views as the anomaly images (the paper's figure),
/// beside the PLY, and they are coloured, not blank.
#[test]
fn the_feature_pca_is_written_as_images_of_the_anomaly_views() {
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let mut scorer = default_scorer(ScoreConfig::default());
    let out = common::tempdir();
    let job = AnomalyJob {
        evaluate: false,
        pca_level: Some(1),
        ..spin_job(2, 120, out.path(), None, 0)
    };
    anomalies(&ctx, &scene, &mut scorer, &job).unwrap();
    assert!(out.path().join("features_pca.ply").exists());
    for view in 0..2 {
        let anomaly = image::open(out.path().join(format!("anomaly_view_{view:03}.png")))
            .unwrap()
            .to_rgb8();
        let pca = image::open(out.path().join(format!("features_pca_view_{view:03}.png")))
            .unwrap()
            .to_rgb8();
        assert_eq!(pca.dimensions(), anomaly.dimensions());
        let colours: std::collections::HashSet<[u8; 3]> = pca.pixels().map(|p| p.0).collect();
        assert!(colours.len() > 20, "view {view}: {} colours", colours.len());
    }
    // A level the model lacks names the flag and the levels it has, before
    // any view is rendered or file written.
    let levels = scorer.meta.model.levels();
    let empty = common::tempdir();
    let bad = AnomalyJob {
        evaluate: false,
        pca_level: Some(levels),
        ..spin_job(2, 120, empty.path(), None, 0)
    };
    let e = anomalies(&ctx, &scene, &mut scorer, &bad)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("--pca-level") && e.contains(&format!("0 to {}", levels - 1)),
        "{e}"
    );
    assert_eq!(std::fs::read_dir(empty.path()).unwrap().count(), 0);
}
