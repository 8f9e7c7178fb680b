//! Δ-Net training: deterministic for a seed, resume reproduces an
//! uninterrupted run, weight files round-trip, bad weight files are clear errors.

mod common;

use std::path::Path;

use scage::anomaly::backend::{NnBackend, choose_device};
use scage::anomaly::delta_net::DeltaNetConfig;
use scage::anomaly::weights;
use scage::train::data::DataConfig;
use scage::train::observed::ObservationRecipe;
use scage::train::{TrainConfig, TrainState, TrainingSource, train};

/// The two tests train concurrently otherwise; determinism is promised for
/// one training at a time in a process (concurrent trainings share Burn's
/// CPU thread pool and autodiff state, and were seen to diverge).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn config(steps: u64) -> TrainConfig {
    TrainConfig {
        model: DeltaNetConfig::new(vec![16, 32, 512], vec![1, 1, 0], vec![1, 1], vec![2, 4, 8])
            .with_patch_size(16),
        data: DataConfig {
            chunk_points: 256,
            ..Default::default()
        },
        scenes: 1,
        mesh_dirs: vec![],
        steps,
        batch: 2,
        learning_rate: 2e-3,
        warmup_steps: 1,
        weight_decay: 0.0,
        seed: 5,
        checkpoint_every: 2,
        recipe: "test".into(),
        source: TrainingSource::Corrupted,
        observation: ObservationRecipe::default(),
        observation_cache: None,
    }
}

fn losses(dir: &Path) -> Vec<f32> {
    let state: TrainState =
        serde_json::from_slice(&std::fs::read(dir.join("state.json")).unwrap()).unwrap();
    state.losses
}

#[test]
fn same_seed_same_losses_and_resume_matches_an_uninterrupted_run() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let (a, b, c) = (common::tempdir(), common::tempdir(), common::tempdir());
    train(&config(4), a.path(), false, &md).unwrap();
    train(&config(4), b.path(), false, &md).unwrap();
    assert_eq!(
        losses(a.path()),
        losses(b.path()),
        "same seed, different losses"
    );
    // Interrupted after 2 steps, then resumed to 4.
    train(&config(2), c.path(), false, &md).unwrap();
    train(&config(4), c.path(), true, &md).unwrap();
    assert_eq!(losses(c.path()), losses(a.path()), "resume diverged");
    for f in [
        "delta_net.bpk",
        "delta_net.json",
        "loss.png",
        "metrics.json",
        "checkpoint.bpk",
        "optimizer.bpk",
    ] {
        assert!(a.path().join(f).exists(), "{f} missing");
    }
}

#[test]
fn weights_round_trip_and_bad_files_are_clear_errors() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let dir = common::tempdir();
    train(&config(2), dir.path(), false, &md).unwrap();
    let path = dir.path().join("delta_net.bpk");
    let (model, meta) = weights::load(&path, &md.device).unwrap();
    let (again, _) = weights::load(&path, &md.device).unwrap();
    let w1: Vec<f32> = model
        .stem
        .weight
        .val()
        .to_data()
        .try_into_vec::<f32>()
        .unwrap();
    let w2: Vec<f32> = again
        .stem
        .weight
        .val()
        .to_data()
        .try_into_vec::<f32>()
        .unwrap();
    assert_eq!(w1, w2);
    assert_eq!(meta.steps, 2);
    // A saved copy loads back identically.
    let copy = dir.path().join("copy.bpk");
    weights::save(&model, &meta, &copy).unwrap();
    let w3: Vec<f32> = weights::load(&copy, &md.device)
        .unwrap()
        .0
        .stem
        .weight
        .val()
        .to_data()
        .try_into_vec::<f32>()
        .unwrap();
    assert_eq!(w1, w3);

    let e = weights::load(&dir.path().join("missing.bpk"), &md.device)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.bpk"), "{e}");
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.bpk");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    std::fs::copy(
        dir.path().join("delta_net.json"),
        dir.path().join("cut.json"),
    )
    .unwrap();
    let e = weights::load(&cut, &md.device).unwrap_err().to_string();
    assert!(
        e.contains("cut.bpk") && (e.contains("truncated") || e.contains("match")),
        "{e}"
    );
    // Weights of one model under the sidecar of another.
    let mut other = meta.clone();
    other.model = DeltaNetConfig::preset(scage::anomaly::delta_net::Preset::Tiny);
    let wrong = dir.path().join("wrong.bpk");
    std::fs::copy(&path, &wrong).unwrap();
    std::fs::write(
        dir.path().join("wrong.json"),
        serde_json::to_vec(&other).unwrap(),
    )
    .unwrap();
    let e = weights::load(&wrong, &md.device).unwrap_err().to_string();
    assert!(e.contains("do not match"), "{e}");
}

#[test]
fn training_on_partial_maps_from_the_pipeline_is_deterministic() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let cfg = TrainConfig {
        source: TrainingSource::Mixed,
        observation: ObservationRecipe {
            maps_per_scene: 2,
            frames: [1, 3],
            min_chunk_points: 64,
            ..Default::default()
        },
        ..config(4)
    };
    let dirs = [common::tempdir(), common::tempdir()];
    let reports: Vec<_> = dirs
        .iter()
        .map(|d| train(&cfg, d.path(), false, &md).unwrap())
        .collect();
    assert!(reports[0].final_loss.is_finite());
    let first = losses(dirs[0].path());
    assert_eq!(first, losses(dirs[1].path()), "same seed, same losses");
    assert_eq!(first.len(), 4);
}
