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

/// The stem's weights, to compare two models' tensors.
fn stem_weights(model: &scage::anomaly::delta_net::DeltaNet) -> Vec<f32> {
    model
        .stem
        .weight
        .val()
        .to_data()
        .try_into_vec::<f32>()
        .unwrap()
}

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
        snapshot_every: None,
        average_snapshots: None,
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
    train(&config(4), a.path(), false, &md, None).unwrap();
    train(&config(4), b.path(), false, &md, None).unwrap();
    assert_eq!(
        losses(a.path()),
        losses(b.path()),
        "same seed, different losses"
    );
    // Interrupted after 2 steps, then resumed to 4.
    train(&config(2), c.path(), false, &md, None).unwrap();
    train(&config(4), c.path(), true, &md, None).unwrap();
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

/// `snapshot_every` keeps the weights at those steps without changing the
/// training: the losses equal a run without snapshots, the last snapshot
/// holds the final tensors, and an earlier one records its own step.
#[test]
fn snapshots_keep_the_weights_at_their_steps_and_change_nothing_else() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let (plain, kept) = (common::tempdir(), common::tempdir());
    train(&config(4), plain.path(), false, &md, None).unwrap();
    let cfg = TrainConfig {
        snapshot_every: Some(2),
        ..config(4)
    };
    train(&cfg, kept.path(), false, &md, None).unwrap();
    assert_eq!(losses(plain.path()), losses(kept.path()));
    let stem = |path: &Path| -> (Vec<f32>, u64) {
        let (model, meta) = weights::load(path, &md.device).unwrap();
        (stem_weights(&model), meta.steps)
    };
    let first = scage::train::snapshot_path(kept.path(), 2);
    let last = scage::train::snapshot_path(kept.path(), 4);
    assert!(first.ends_with("snapshots/step_000002.bpk"), "{first:?}");
    assert_eq!(stem(&first).1, 2);
    let (last_w, last_steps) = stem(&last);
    assert_eq!(last_steps, 4);
    assert_eq!(last_w, stem(&kept.path().join("delta_net.bpk")).0);
    assert_ne!(
        stem(&first).0,
        last_w,
        "two steps of training moved the weights"
    );
    let mut kept_files: Vec<String> = std::fs::read_dir(kept.path().join("snapshots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept_files.sort();
    assert_eq!(
        kept_files,
        [
            "step_000002.bpk",
            "step_000002.json",
            "step_000004.bpk",
            "step_000004.json"
        ],
        "each snapshot with its sidecar, nothing else"
    );
    let zero = TrainConfig {
        snapshot_every: Some(0),
        ..config(4)
    };
    let e = train(&zero, common::tempdir().path(), false, &md, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("snapshot"), "{e}");
}

/// `average_snapshots` ships the mean of the last snapshots: the final file
/// is the parameter-wise mean of the snapshots of its recorded steps (and
/// not the final weights), the training itself is unchanged, and settings
/// that cannot give those snapshots are refused by flag name.
#[test]
fn an_averaged_run_ships_the_mean_of_its_last_snapshots() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let dir = common::tempdir();
    let cfg = TrainConfig {
        snapshot_every: Some(1),
        average_snapshots: Some(2),
        ..config(3)
    };
    train(&cfg, dir.path(), false, &md, None).unwrap();
    let (shipped, meta) = weights::load(&dir.path().join("delta_net.bpk"), &md.device).unwrap();
    assert_eq!(meta.averaged_steps, [2, 3]);
    assert_eq!(meta.steps, 3);
    assert!(meta.complete_q99_m.is_some(), "the average is calibrated");
    let snapshot = |s| {
        weights::load(&scage::train::snapshot_path(dir.path(), s), &md.device)
            .unwrap()
            .0
    };
    let mean = scage::train::average::average(&[snapshot(2), snapshot(3)]).unwrap();
    assert_eq!(stem_weights(&shipped), stem_weights(&mean));
    assert_ne!(stem_weights(&shipped), stem_weights(&snapshot(3)));
    let plain = common::tempdir();
    train(&config(3), plain.path(), false, &md, None).unwrap();
    assert_eq!(
        losses(plain.path()),
        losses(dir.path()),
        "training unchanged"
    );
    for (every, k) in [(None, 2), (Some(2), 1), (Some(1), 4), (Some(1), 0)] {
        let bad = TrainConfig {
            snapshot_every: every,
            average_snapshots: Some(k),
            ..config(3)
        };
        let e = train(&bad, common::tempdir().path(), false, &md, None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--average-snapshots"), "{every:?} {k}: {e}");
    }
}

#[test]
fn weights_round_trip_and_bad_files_are_clear_errors() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let dir = common::tempdir();
    train(&config(2), dir.path(), false, &md, None).unwrap();
    let path = dir.path().join("delta_net.bpk");
    let (model, meta) = weights::load(&path, &md.device).unwrap();
    let (again, _) = weights::load(&path, &md.device).unwrap();
    let w1 = stem_weights(&model);
    assert_eq!(w1, stem_weights(&again));
    assert_eq!(meta.steps, 2);
    // A saved copy loads back identically.
    let copy = dir.path().join("copy.bpk");
    weights::save(&model, &meta, &copy).unwrap();
    assert_eq!(
        w1,
        stem_weights(&weights::load(&copy, &md.device).unwrap().0)
    );

    let e = weights::load(&dir.path().join("missing.bpk"), &md.device)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.bpk"), "{e}");
    // Weights without their sidecar name both files.
    let lone = dir.path().join("lone.bpk");
    std::fs::copy(&path, &lone).unwrap();
    let e = weights::load(&lone, &md.device).unwrap_err().to_string();
    assert!(
        e.contains("lone.bpk") && e.contains("lone.json") && e.contains("sidecar"),
        "{e}"
    );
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
        .map(|d| train(&cfg, d.path(), false, &md, None).unwrap())
        .collect();
    assert!(reports[0].final_loss.is_finite());
    let first = losses(dirs[0].path());
    assert_eq!(first, losses(dirs[1].path()), "same seed, same losses");
    assert_eq!(first.len(), 4);
}

#[test]
fn a_view_direction_model_trains_on_partial_maps_and_scores_with_directions() {
    use glam::Vec3;
    use scage::anomaly::chunks::{AnomalyScorer, ScoreConfig};
    use scage::map::SurfacePoint;
    use scage::train::observed::ObservedTarget;
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let base = config(3);
    let cfg = TrainConfig {
        model: base.model.clone().with_view_dir_input(true),
        source: TrainingSource::Observed,
        observation: ObservationRecipe {
            maps_per_scene: 2,
            frames: [1, 3],
            min_chunk_points: 64,
            target: ObservedTarget::Shift,
            ..Default::default()
        },
        ..base
    };
    // Corrupted complete surface has no sensor: refused, naming the flag.
    let corrupted = TrainConfig {
        source: TrainingSource::Corrupted,
        ..cfg.clone()
    };
    let dir = common::tempdir();
    let e = train(&corrupted, dir.path(), false, &md, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--view-dir-input"), "{e}");

    let report = train(&cfg, dir.path(), false, &md, None).unwrap();
    assert!(report.final_loss.is_finite());
    let (model, meta) = weights::load(&dir.path().join("delta_net.bpk"), &md.device).unwrap();
    assert!(meta.model.view_dir_input);
    assert_eq!(meta.model.in_features(), 6);
    assert_eq!(model.stem.weight.dims(), [6, meta.model.channels[0]]);

    // A sidecar written before the field existed (the `tiny` model's)
    // reads as positions only.
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/delta_net_tiny.bpk");
    let sidecar = std::fs::read_to_string(tiny.with_extension("json")).unwrap();
    assert!(!sidecar.contains("view_dir_input"));
    let (old_model, old) = weights::load(&tiny, &md.device).unwrap();
    assert!(!old.model.view_dir_input);
    assert_eq!(old.model.in_features(), 3);
    assert_eq!(old_model.stem.weight.dims(), [3, old.model.channels[0]]);

    // The scorer feeds the directions: the same positions seen from the
    // other side score differently.
    let voxel = 0.05;
    let floor: Vec<Vec3> = (0..30)
        .flat_map(|i| (0..30).map(move |j| Vec3::new(i as f32 * voxel, j as f32 * voxel, 0.0)))
        .collect();
    let seen_from = |z: f32| -> Vec<SurfacePoint> {
        floor
            .iter()
            .map(|p| SurfacePoint {
                voxel: scage::geom::floor_ivec3(*p / voxel),
                position: *p,
                seen_from: Vec3::new(0.7, 0.7, z),
                count: 1,
            })
            .collect()
    };
    let config = ScoreConfig {
        chunk_points: 256,
        ..Default::default()
    };
    let mut scorer = AnomalyScorer::new(model, meta, md, config);
    let above = scorer.score(&seen_from(1.2)).unwrap().raw;
    scorer.reset();
    let below = scorer.score(&seen_from(-1.2)).unwrap().raw;
    let differ = above
        .iter()
        .zip(&below)
        .filter(|(a, b)| (*a - *b).abs() > 1e-6)
        .count();
    assert!(
        differ > above.len() / 2,
        "only {differ} of {} points change with the view direction",
        above.len()
    );
}

/// A shift sample's point weights make its loss the weighted mean of the
/// per-point squared errors: weights all equal give the unweighted loss,
/// and a loss with weights 1 on one half and 3 on the other is the
/// weighted combination of the two halves' losses. `--depth-weighted-loss`
/// samples weigh a point by 1 − its rank over the chunk's size, and the
/// flag is refused without the shift target.
#[test]
fn a_weighted_shift_loss_is_the_weighted_mean_of_per_point_errors() {
    use burn::prelude::Device;
    use glam::Vec3;
    use scage::train::batch_loss;
    use scage::train::data::Sample;
    let (model, cfg) = common::small_model_on_flex();
    let flex = Device::flex();
    let n = 200;
    let input: Vec<Vec3> = (0..n)
        .map(|i| {
            Vec3::new(
                (i % 20) as f32 * 0.05 - 0.5,
                (i / 20) as f32 * 0.05 - 0.25,
                0.0,
            )
        })
        .collect();
    let shift: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(0.0, 0.0, if i < n / 2 { 0.2 } else { 0.01 }))
        .collect();
    let loss = |point_weights: Vec<f32>| -> f64 {
        let s = Sample {
            input: input.clone(),
            view_dirs: Vec::new(),
            target: Vec::new(),
            target_shift: Some(shift.clone()),
            point_weights,
        };
        f64::from(batch_loss(&model, &cfg, &[s], 0, &flex).into_scalar::<f32>())
    };
    let halves =
        |a: f32, b: f32| -> Vec<f32> { (0..n).map(|i| if i < n / 2 { a } else { b }).collect() };
    let uniform = loss(Vec::new());
    let first = loss(halves(1.0, 0.0));
    let second = loss(halves(0.0, 1.0));
    assert!(
        (first - second).abs() > 1e-3 * uniform,
        "the halves' errors differ"
    );
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-5 * a.abs().max(1e-6);
    assert!(close(loss(vec![2.0; n]), uniform));
    assert!(
        close((first + second) / 2.0, uniform),
        "{first} {second} {uniform}"
    );
    let weighted = loss(halves(1.0, 3.0));
    assert!(close(weighted, (first + 3.0 * second) / 4.0), "{weighted}");

    // The recipe's depth weights, and the flag's check.
    use scage::anomaly::chunks::{Chunking, ScoreConfig};
    use scage::scene::{Scene, load::LoadOptions};
    use scage::train::observed::{ObservedData, ObservedTarget};
    let recipe = ObservationRecipe {
        maps_per_scene: 1,
        frames: [2, 3],
        noise_fraction: 0.0,
        min_chunk_points: 64,
        target: ObservedTarget::Shift,
        depth_weighted_loss: true,
        ..Default::default()
    };
    let score = ScoreConfig {
        chunk_points: 512,
        chunking: Chunking::Overlapping,
        ..Default::default()
    };
    let mut d = ObservedData::new(recipe, score, 0.05).unwrap();
    let scene = Scene::load("proc:tiny", &LoadOptions::default()).unwrap();
    d.add_scene(&scene, 7, None, None).unwrap();
    let s = d.sample(1, 0).unwrap();
    let m = s.input.len();
    assert_eq!(s.point_weights.len(), m);
    for (i, w) in s.point_weights.iter().enumerate() {
        assert!((w - (1.0 - i as f32 / m as f32)).abs() < 1e-6);
    }
    let md = choose_device(None, NnBackend::Flex).unwrap();
    let mut surface = config(1);
    surface.source = TrainingSource::Observed;
    surface.observation.depth_weighted_loss = true;
    let dir = common::tempdir();
    let err = train(&surface, dir.path(), false, &md, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("--depth-weighted-loss"), "{err}");
}
