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

fn run(noise: Option<(DepthNoise, u64)>, out: &std::path::Path) -> AnomalySummary {
    let ctx = common::gpu();
    let scene = Scene::load("proc:tiny", &Default::default()).unwrap();
    let device = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&device.device).unwrap();
    let mut scorer = AnomalyScorer::new(model, meta, device, ScoreConfig::default());
    let job = AnomalyJob {
        poses: Vec::new(),
        spin: 2,
        intrinsics: Intrinsics::from_fov(160, 160, 77.32f32.to_radians(), 5.0),
        map: MapConfig::default(),
        score: ScoreConfig::default(),
        surface: Default::default(),
        out_dir: out.to_path_buf(),
        evaluate: true,
        pca_level: None,
        noise,
        seed: 3,
    };
    let summary = anomalies(&ctx, &scene, &mut scorer, &job).unwrap();
    for file in ["anomaly.ply", "anomaly_view_000.png", "scores.json"] {
        assert!(out.join(file).exists(), "{file}");
    }
    summary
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
        for v in [a.delta_net, a.sparsity, a.unknown_neighbourhood] {
            assert!((0.0..=1.0).contains(&v), "{a:?}");
        }
    }
    let d_clean = clean.auroc.unwrap().map_to_surface_mean_m;
    let d_noisy = noisy.auroc.unwrap().map_to_surface_mean_m;
    assert!(d_clean < 0.03, "clean P̃ lies on the surface: {d_clean} m");
    assert!(
        d_noisy > 1.5 * d_clean && d_noisy > 0.01,
        "noisy P̃ leaves it: {d_noisy} m vs {d_clean} m"
    );
}
