//! Exploration end to end on the tiny procedural scene: every policy
//! explores beyond its initial turn within a small budget; the same seed
//! gives the same trajectory; an interrupted bench resumes to the same table
//! as an uninterrupted one (and shards merge to it); bad starts and scenes
//! are clear errors.

mod common;

use glam::Vec3;
use scage::anomaly::backend::{NnBackend, choose_device};
use scage::bench::{self, Suite};
use scage::episode::{EpisodeConfig, EpisodeResult, RobotConfig, Start, run_episode, run_spec};
use scage::gpu::GpuContext;
use scage::policy::PolicyKind;
use scage::policy::registry::{LoadedModel, PolicySpec, make_policy};
use scage::scene::Scene;
use scage::sensor::camera::Pose;

fn tiny() -> Scene {
    Scene::load("proc:tiny", &Default::default()).unwrap()
}

fn model() -> LoadedModel {
    let device = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&device.device).unwrap();
    LoadedModel {
        model,
        meta,
        device,
        ensemble: Vec::new(),
    }
}

fn run(kind: PolicyKind, steps: u32, seed: u64, model: Option<&LoadedModel>) -> EpisodeResult {
    let ctx = common::gpu();
    let cfg = EpisodeConfig {
        step_budget: Some(steps),
        seed,
        ..Default::default()
    };
    run_spec(&ctx, &tiny(), 0, &PolicySpec::new(kind), model, &cfg, None)
        .unwrap()
        .0
}

/// Frames of the initial full turn (every policy starts with it): the
/// first frame, then one per turn step of at most `max_turn_rad`.
fn turn_frames() -> usize {
    let max_turn = RobotConfig::default().max_turn_rad;
    (std::f32::consts::TAU / max_turn).ceil() as usize
}

/// Coverage after the initial full turn.
fn after_turn(r: &EpisodeResult) -> f64 {
    r.records[turn_frames() - 1].coverage
}

fn check_explores(r: &EpisodeResult, min_coverage: f64) {
    let turn = after_turn(r);
    eprintln!(
        "{}: coverage {:.3} (after the turn {:.3}), Chamfer {:.2}e-3, path {:.2} m, {} steps, {}",
        r.policy, r.coverage, turn, r.surface.chamfer_e3, r.path_length_m, r.steps, r.stop_reason
    );
    assert_eq!(
        r.steps, r.step_budget,
        "{}: stopped early: {}",
        r.policy, r.stop_reason
    );
    assert!(
        r.path_length_m > 1.0,
        "{}: moved only {} m",
        r.policy,
        r.path_length_m
    );
    assert!(
        r.coverage >= min_coverage,
        "{}: coverage {} < {min_coverage}",
        r.policy,
        r.coverage
    );
    assert!(
        r.coverage > turn + 0.03,
        "{}: coverage {} barely beyond the initial turn's {turn}",
        r.policy,
        r.coverage
    );
    assert!(r.surface.chamfer_e3.is_finite());
}

#[test]
fn frontier_explores_the_tiny_scene() {
    check_explores(&run(PolicyKind::Frontier, 90, 1, None), 0.9);
}

#[test]
fn nbvp_explores_the_tiny_scene() {
    check_explores(&run(PolicyKind::Nbvp, 90, 1, None), 0.9);
}

#[test]
fn scage_explores_the_tiny_scene_with_the_shipped_weights() {
    let m = model();
    check_explores(&run(PolicyKind::Scage, 90, 1, Some(&m)), 0.9);
}

#[test]
fn an_episode_records_the_free_space_rule_it_was_measured_under() {
    let ctx = common::gpu();
    let cfg = EpisodeConfig {
        step_budget: Some(12),
        seed: 3,
        ..Default::default()
    };
    let spec = PolicySpec::new(PolicyKind::Frontier);
    let mut scene = tiny();
    let flood = run_spec(&ctx, &scene, 0, &spec, None, &cfg, None)
        .unwrap()
        .0;
    scene.free_space = scage::scene::FreeSpaceRule::UnderRoof;
    let roofed = run_spec(&ctx, &scene, 0, &spec, None, &cfg, None)
        .unwrap()
        .0;
    let json = |r: &EpisodeResult| serde_json::to_value(r).unwrap();
    assert!(json(&flood).get("free_space").is_none());
    assert_eq!(json(&roofed)["free_space"], "under-roof");
    // The policy never sees the ground truth: the same path under either rule.
    assert_eq!(trajectory(&flood), trajectory(&roofed));
    // A procedural apartment has a ceiling over all of its rooms: the same
    // free space, so the same coverage.
    assert_eq!(flood.coverage, roofed.coverage);
}

/// A 30-step episode of the model-free policy `label` on `tiny`, seed 5,
/// from its first start.
fn tiny_30_step_episode(ctx: &GpuContext, label: &str) -> EpisodeResult {
    let cfg = EpisodeConfig {
        step_budget: Some(30),
        seed: 5,
        ..Default::default()
    };
    let spec = PolicySpec::parse(label).unwrap();
    run_spec(ctx, &tiny(), 0, &spec, None, &cfg, None)
        .unwrap()
        .0
}

fn trajectory(r: &EpisodeResult) -> String {
    serde_json::to_string(&r.records).unwrap()
}

#[test]
fn the_same_seed_gives_the_same_trajectory() {
    let m = model();
    for kind in [PolicyKind::Frontier, PolicyKind::Nbvp, PolicyKind::Scage] {
        let mm = (kind == PolicyKind::Scage).then_some(&m);
        let a = run(kind, 45, 7, mm);
        let b = run(kind, 45, 7, mm);
        assert_eq!(trajectory(&a), trajectory(&b), "{kind:?}");
        assert_eq!(a.surface.chamfer_e3, b.surface.chamfer_e3);
    }
    // A different seed is a different episode (NBVP's random tree).
    let a = run(PolicyKind::Nbvp, 45, 7, None);
    let c = run(PolicyKind::Nbvp, 45, 8, None);
    assert_ne!(trajectory(&a), trajectory(&c));
}

fn tiny_suite() -> Suite {
    Suite {
        name: "tiny".into(),
        scenes: vec![bench::SuiteEntry {
            scene: "proc:tiny".into(),
            step_budget: Some(30),
            starts: vec![],
            up: None,
            scale: None,
            free_space: None,
        }],
        policy_config: Default::default(),
        base: ".".into(),
    }
}

#[test]
fn a_suite_file_sets_policy_configs_and_episodes_record_them() {
    let dir = common::tempdir();
    let file = dir.path().join("suite.json");
    std::fs::write(
        &file,
        r#"{"name": "t", "scenes": [{"scene": "proc:tiny", "step_budget": 25}],
            "policy_config": {"frontier": {"min_cluster_voxels": 40}, "nbvp": {"nodes": 12}}}"#,
    )
    .unwrap();
    let suite = Suite::load(file.to_str().unwrap()).unwrap();
    assert_eq!(suite.policy_config.frontier.min_cluster_voxels, 40);
    assert_eq!(suite.policy_config.nbvp.nodes, 12);
    // Fields not named keep their defaults.
    assert_eq!(
        suite.policy_config.nbvp.lambda,
        scage::policy::nbvp::NbvpConfig::default().lambda
    );
    let ctx = common::gpu();
    let policies = [PolicySpec::new(PolicyKind::Nbvp)];
    let episodes = bench::plan_episodes(&suite, &policies, 1, 1);
    let out = common::tempdir();
    bench::run_bench(
        &ctx,
        &suite,
        &episodes,
        None,
        &EpisodeConfig::default(),
        out.path(),
        (0, 1),
    )
    .unwrap();
    let recorded = bench::read_episodes(out.path()).unwrap();
    assert_eq!(
        recorded[0].policy_config["nodes"], 12,
        "{:?}",
        recorded[0].policy_config
    );

    // A misspelt field is an error naming the file, not silently ignored.
    std::fs::write(
        &file,
        r#"{"name": "t", "scenes": [], "policy_config": {"nbvp": {"node": 12}}}"#,
    )
    .unwrap();
    let e = Suite::load(file.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("suite.json") && e.contains("node"), "{e}");
}

/// (episodes run, episodes skipped) of a bench call in which none failed.
fn counts(p: scage::Result<bench::BenchProgress>) -> (usize, usize) {
    let p = p.unwrap();
    assert!(p.failed.is_empty(), "{:?}", p.failed);
    (p.ran, p.skipped)
}

#[test]
fn a_failed_episode_is_recorded_the_others_run_and_a_rerun_retries_only_it() {
    let ctx = common::gpu();
    let dir = common::tempdir();
    let tiny = tiny();
    let start = tiny.start_poses[0];
    let mut suite = tiny_suite();
    suite.base = dir.path().into();
    suite.scenes.push(bench::SuiteEntry {
        scene: "later.ply".into(),
        step_budget: Some(20),
        starts: vec![[
            start.position.x,
            start.position.y,
            start.position.z,
            start.yaw_rad.to_degrees(),
        ]],
        up: Some(scage::scene::load::UpAxis::Z),
        scale: None,
        free_space: None,
    });
    // The mesh scene is listed first, so the failure comes before an episode that runs.
    suite.scenes.reverse();
    let policies = [PolicySpec::new(PolicyKind::Frontier)];
    let episodes = bench::plan_episodes(&suite, &policies, 1, 1);
    let out = common::tempdir();
    let template = EpisodeConfig::default();
    let bench_in = |episodes: &[bench::EpisodeId], out: &std::path::Path, shard| {
        bench::run_bench(&ctx, &suite, episodes, None, &template, out, shard)
    };
    let first = bench_in(&episodes, out.path(), (0, 1)).unwrap();
    assert_eq!((first.ran, first.skipped, first.failed.len()), (1, 0, 1));
    let failure = &first.failed[0];
    assert_eq!(
        (failure.policy.as_str(), failure.start, failure.run),
        ("frontier", 0, 0)
    );
    assert_eq!(failure.scene, "later.ply");
    assert!(failure.error.contains("later.ply"), "{}", failure.error);
    assert_eq!(bench::read_failures(out.path()).unwrap(), first.failed);
    let report = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    assert!(
        report.contains("Failed episodes (1") && report.contains("later.ply"),
        "{report}"
    );
    assert_eq!(bench::read_episodes(out.path()).unwrap().len(), 1);

    // The mesh appears; the rerun runs only the failed episode.
    scage::scene::write_ply::write_mesh_ply(&dir.path().join("later.ply"), &tiny.mesh).unwrap();
    assert_eq!(counts(bench_in(&episodes, out.path(), (0, 1))), (1, 1));
    assert!(bench::read_failures(out.path()).unwrap().is_empty());
    let report = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    assert!(!report.contains("Failed episodes"), "{report}");
    assert_eq!(bench::read_episodes(out.path()).unwrap().len(), 2);
}

#[test]
fn an_interrupted_bench_resumes_to_the_same_table_and_shards_merge_to_it() {
    let ctx = common::gpu();
    let suite = tiny_suite();
    let policies = [
        PolicySpec::new(PolicyKind::Frontier),
        PolicySpec::new(PolicyKind::Nbvp),
    ];
    let episodes = bench::plan_episodes(&suite, &policies, 1, 2);
    assert_eq!(episodes.len(), 4);
    let template = EpisodeConfig::default();
    let bench_in = |episodes: &[bench::EpisodeId], out: &std::path::Path, shard| {
        bench::run_bench(&ctx, &suite, episodes, None, &template, out, shard)
    };

    let whole = common::tempdir();
    assert_eq!(counts(bench_in(&episodes, whole.path(), (0, 1))), (4, 0));
    // Compute seconds are wall-clock; everything before them must match exactly.
    let results = |dir: &std::path::Path| {
        bench::write_report(dir).unwrap();
        let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
        assert!(md.contains(bench::COMPUTE_HEADING), "{md}");
        bench::results_part(&md).to_string()
    };
    let expected = results(whole.path());
    assert!(
        expected.contains("frontier") && expected.contains("nbvp"),
        "{expected}"
    );

    // Interrupted after one episode, with a half-written temporary file left behind.
    let resumed = common::tempdir();
    bench_in(&episodes[..1], resumed.path(), (0, 1)).unwrap();
    std::fs::write(
        resumed.path().join("episodes").join(".partial.json.tmp"),
        b"{\"trunc",
    )
    .unwrap();
    assert_eq!(counts(bench_in(&episodes, resumed.path(), (0, 1))), (3, 1));
    assert_eq!(results(resumed.path()), expected);
    assert_eq!(bench::read_episodes(resumed.path()).unwrap().len(), 4);

    // Two shards, merged.
    let (s0, s1, merged) = (common::tempdir(), common::tempdir(), common::tempdir());
    assert_eq!(counts(bench_in(&episodes, s0.path(), (0, 2))), (2, 0));
    assert_eq!(counts(bench_in(&episodes, s1.path(), (1, 2))), (2, 0));
    assert_eq!(
        bench::merge(
            &[s0.path().into(), s1.path().into(), s0.path().into()],
            merged.path()
        )
        .unwrap(),
        4
    );
    assert_eq!(results(merged.path()), expected);
}

#[test]
fn bad_start_poses_are_clear_errors() {
    let ctx = common::gpu();
    let scene = tiny();
    let cfg = EpisodeConfig {
        step_budget: Some(5),
        ..Default::default()
    };
    let mut policy = make_policy(
        &PolicySpec::new(PolicyKind::Frontier),
        None,
        &Default::default(),
    )
    .unwrap();
    let mut err = |pose: Pose| {
        run_episode(
            &ctx,
            &scene,
            Start::Pose { pose, label: 0 },
            &cfg,
            policy.as_mut(),
            None,
        )
        .expect_err("an error")
        .to_string()
    };
    let p0 = scene.start_poses[0].position;

    let e = err(Pose::new(Vec3::new(p0.x, p0.y, 0.1), 0.0, 0.0));
    assert!(e.contains("start pose") && e.contains("band"), "{e}");
    let e = err(Pose::new(Vec3::new(-5.0, p0.y, p0.z), 0.0, 0.0));
    assert!(e.contains("start pose") && e.contains("outside"), "{e}");
    let e = err(Pose::new(Vec3::new(p0.x, f32::NAN, p0.z), 0.0, 0.0));
    assert!(e.contains("start pose"), "{e}");
    // Inside a wall: just inside the outer wall at the interior's edge.
    let wall = Vec3::new(scene.explore_bounds.min.x + 0.02, p0.y, p0.z);
    let e = err(Pose::new(wall, 0.0, 0.0));
    assert!(e.contains("start pose") && e.contains("obstacle"), "{e}");
    // A start index the scene does not have.
    let e = run_episode(&ctx, &scene, Start::Listed(99), &cfg, policy.as_mut(), None)
        .expect_err("an error")
        .to_string();
    assert!(e.contains("--start") && e.contains("start poses"), "{e}");
}

#[test]
fn a_scene_with_nothing_to_explore_is_a_clear_error() {
    // A single floor quad: no room to stand in.
    let dir = common::tempdir();
    let path = dir.path().join("floor.obj");
    std::fs::write(
        &path,
        "v 0 0 0\nv 4 0 0\nv 4 4 0\nv 0 4 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    let scene = Scene::load(path.to_str().unwrap(), &Default::default()).unwrap();
    let ctx = common::gpu();
    let cfg = EpisodeConfig {
        step_budget: Some(5),
        ..Default::default()
    };
    let mut policy = make_policy(
        &PolicySpec::new(PolicyKind::Frontier),
        None,
        &Default::default(),
    )
    .unwrap();
    let pose = scene.default_pose();
    let start = Start::Pose { pose, label: 0 };
    let e = run_episode(&ctx, &scene, start, &cfg, policy.as_mut(), None)
        .expect_err("an error")
        .to_string();
    assert!(e.contains("start pose"), "{e}");
}

#[test]
fn policy_labels_parse_and_round_trip() {
    for label in [
        "scage",
        "frontier",
        "nbvp",
        "scage[s]",
        "scage[s/d]",
        "scage[g/d]",
        "scage+lookahead",
        "scage*",
        "nbvp*",
        "scage[g/d]*",
        "scage+cal",
        "scage+cal*",
        "scage+blind",
        "scage+cal+blind*",
        "scage+blend",
        "scage+blend+blind*",
        "scage+cal+blend+blind",
        "scage+split",
        "scage+cal+blend+split+blind*",
        "scage+split+blind+relocate",
        "scage+relocate*",
        "nbvp+align*",
        "scage+split+blind+align*",
        "scage+blindmask",
        "scage+split+blindmask+relocate*",
    ] {
        assert_eq!(PolicySpec::parse(label).unwrap().label(), label);
    }
    assert!(PolicySpec::parse("scage").unwrap().lookahead.is_none());
    assert!(PolicySpec::parse("scage*").unwrap().noisy);
    for bad in [
        "",
        "frontiernet",
        "nbvp[s]",
        "frontier+lookahead",
        "frontier+cal",
        "nbvp+blend",
        "scage+blind+blend",
        "scage+cal+lookahead",
        "scage+blind+cal",
        "frontier+blind",
        "frontier+blindmask",
        "scage+blindmask+split",
        "nbvp+split",
        "scage+blind+split",
        "scage+relocate+split",
        "nbvp+relocate",
        "scage+align+split",
        "frontier*+align",
        "scage[x]",
        "scage[s",
    ] {
        let e = PolicySpec::parse(bad).expect_err(bad).to_string();
        assert!(e.contains("--policies"), "{e}");
    }
    assert_eq!(bench::parse_shard("1/3").unwrap(), (1, 3));
    for bad in ["3/3", "1", "a/b", "0/0"] {
        assert!(bench::parse_shard(bad).is_err(), "{bad}");
    }
}

#[test]
fn aligned_noisy_frames_are_scaled_onto_the_map_and_named_so() {
    let ctx = common::gpu();
    let episode = |label: &str| tiny_30_step_episode(&ctx, label);
    let plain = episode("frontier*");
    let aligned = episode("frontier+align*");
    assert_eq!(aligned.policy, "frontier+align*");
    assert!(plain.depth_align.is_none());
    let summary = aligned.depth_align.expect("an alignment summary");
    let (a, p) = (&aligned.surface, &plain.surface);
    eprintln!("{summary:?}\naligned {a:?}\nas measured {p:?}");
    // The first frame has no map to align to; every later one sees the
    // walls the turn has mapped.
    assert_eq!(summary.frames_aligned + summary.frames_left, 30);
    assert!(
        summary.frames_left >= 1 && summary.frames_aligned >= 25,
        "{summary:?}"
    );
    // The noise model's frame-wide scale error is 3 % (one sigma) and
    // half of each measured correction is applied: corrections of about a
    // per cent, not zero and not wild.
    assert!(
        (0.005..0.08).contains(&summary.mean_abs_correction),
        "{summary:?}"
    );
    // Frames that agree put each surface in fewer voxels, nearer to where
    // it is: fewer P̃ points, closer to the ground truth, more of them
    // within 5 cm of it.
    assert!(a.reconstruction_points < p.reconstruction_points);
    assert!(a.accuracy_m2 < p.accuracy_m2);
    assert!(a.precision_5cm > p.precision_5cm);
    // Same seed, same episode.
    assert_eq!(
        trajectory(&episode("frontier+align*")),
        trajectory(&aligned)
    );
}

#[test]
fn carved_noisy_episodes_hold_less_wrongly_occupied_coverage_and_are_named_so() {
    let ctx = common::gpu();
    let episode = |label: &str| tiny_30_step_episode(&ctx, label);
    let plain = episode("frontier*");
    let carved = episode("frontier+carve*");
    assert_eq!(carved.policy, "frontier+carve*");
    // Coverage that is not correct: occupied voxels in GT free space away
    // from any surface, the band noisy depth puts in front of walls.
    let wrong = |e: &scage::episode::EpisodeResult| e.coverage - e.correct_coverage.unwrap();
    eprintln!(
        "plain {:.4} − {:.4}, carved {:.4} − {:.4}",
        plain.coverage,
        plain.correct_coverage.unwrap(),
        carved.coverage,
        carved.correct_coverage.unwrap()
    );
    assert!(wrong(&plain) > 0.005, "{}", wrong(&plain));
    assert!(
        wrong(&carved) < 0.5 * wrong(&plain),
        "{} against {}",
        wrong(&carved),
        wrong(&plain)
    );
    // Same seed, same episode.
    assert_eq!(trajectory(&episode("frontier+carve*")), trajectory(&carved));
}

#[test]
fn scage_cal_scores_with_the_calibrated_normalisation_under_its_own_name() {
    let shift =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/delta_net_fast_shift.bpk");
    let model = LoadedModel::load(Some(&shift), NnBackend::Flex, None).unwrap();
    let configs = scage::policy::registry::PolicyConfigs::default();
    let policy =
        |label: &str| make_policy(&PolicySpec::parse(label).unwrap(), Some(&model), &configs);
    let cal = policy("scage+cal*").unwrap();
    assert_eq!(cal.name(), "scage+cal");
    assert_eq!(cal.config_json()["score"]["normalisation"], "calibrated");
    let paper = policy("scage").unwrap();
    assert_eq!(paper.name(), "scage");
    assert_eq!(paper.config_json()["score"]["normalisation"], "min_max");
    assert!(paper.config_json()["blind_cone_margin_m"].is_null());
    // The record names the weights that scored (recipe and calibration).
    let weights = &paper.config_json()["weights"];
    assert!(
        weights["recipe"]
            .as_str()
            .unwrap()
            .contains("--target shift"),
        "{weights}"
    );
    assert!(
        weights["complete_q99_m"].as_f64().unwrap() > 0.0,
        "{weights}"
    );
    let blind = policy("scage+cal+blind").unwrap();
    assert_eq!(blind.name(), "scage+cal+blind");
    assert_eq!(blind.config_json()["blind_cone_margin_m"], 0.3f32 as f64);
    // The default records no blind_cone_keep_scale, so old episodes' settings stay equal.
    assert!(blind.config_json().get("blind_cone_keep_scale").is_none());
    let mask = policy("scage+blindmask").unwrap();
    assert_eq!(mask.name(), "scage+blindmask");
    assert_eq!(mask.config_json()["blind_cone_margin_m"], 0.3f32 as f64);
    assert_eq!(mask.config_json()["blind_cone_keep_scale"], true);
    assert!(paper.config_json()["cluster"]["max_radius_m"].is_null());
    let split = policy("scage+split").unwrap();
    assert_eq!(split.name(), "scage+split");
    assert_eq!(split.config_json()["cluster"]["max_radius_m"], 1.0);
    assert_eq!(paper.config_json()["views"]["relocate"], false);
    let relocate = policy("scage+split+blind+relocate*").unwrap();
    assert_eq!(relocate.name(), "scage+split+blind+relocate");
    assert_eq!(relocate.config_json()["views"]["relocate"], true);
    // Weights without a calibration (the paper-recipe `tiny` file) are
    // refused when the policy is built, before the episode starts.
    let tiny = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/delta_net_tiny.bpk");
    let uncalibrated = LoadedModel::load(Some(&tiny), NnBackend::Flex, None).unwrap();
    assert!(uncalibrated.meta.complete_q99_m.is_none());
    let Err(err) = make_policy(
        &PolicySpec::parse("scage+cal").unwrap(),
        Some(&uncalibrated),
        &configs,
    ) else {
        panic!("weights without a calibration must be refused");
    };
    assert!(err.to_string().contains("complete_q99_m"), "{err}");
}

#[test]
fn a_suite_file_names_meshes_relative_to_itself_with_up_axis_budget_and_starts() {
    let dir = common::tempdir();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    // proc:tiny written Y-up, as HM3D's .glb files are.
    scage::scene::write_glb::write_mesh_glb(&dir.path().join("meshes/tiny.glb"), &tiny().mesh)
        .unwrap();
    let file = dir.path().join("suite.json");
    std::fs::write(
        &file,
        r#"{"name": "mine", "scenes": [
            {"scene": "meshes/tiny.glb", "step_budget": 12, "up": "y", "starts": [[1.0, 1.0, 1.2, 90.0]]},
            {"scene": "proc:tiny"}]}"#,
    )
    .unwrap();
    let suite = Suite::load(file.to_str().unwrap()).unwrap();
    assert_eq!(suite.name, "mine");
    let from_file = suite.scene(&suite.scenes[0]).unwrap();
    assert_eq!(from_file.step_budget, 12);
    assert_eq!(from_file.start_poses.len(), 1);
    assert_eq!(from_file.start_poses[0].position, Vec3::new(1.0, 1.0, 1.2));
    // Y-up file → the same Z-up world as the procedural original.
    let (a, b) = (from_file.mesh.bounds(), tiny().mesh.bounds());
    assert!(
        (a.min - b.min).abs().max_element() < 1e-4 && (a.max - b.max).abs().max_element() < 1e-4
    );
    let named = suite.scene(&suite.scenes[1]).unwrap();
    assert_eq!(named.step_budget, tiny().step_budget);

    std::fs::write(&file, r#"{"name": "x", "scenes": [{"scene": 3}]}"#).unwrap();
    let e = Suite::load(file.to_str().unwrap())
        .expect_err("bad suite")
        .to_string();
    assert!(e.contains("suite.json"), "{e}");
}

#[test]
fn the_declared_explore_box_is_what_planners_see() {
    let ctx = common::gpu();
    let scene = tiny();
    let spec = PolicySpec::new(PolicyKind::Frontier);
    let run_with = |explore_box| {
        let cfg = EpisodeConfig {
            step_budget: Some(40),
            seed: 3,
            explore_box,
            ..Default::default()
        };
        run_spec(&ctx, &scene, 0, &spec, None, &cfg, None)
            .unwrap()
            .0
    };
    // Declaring the scene's own bounds is the default.
    let default = run_with(None);
    let declared = run_with(Some(scene.explore_bounds));
    assert_eq!(trajectory(&default), trajectory(&declared));
    // A box that ends just past the start keeps frontiers beyond it out of
    // the planner's view, so the episode differs.
    let mut small = scene.explore_bounds;
    small.max.x = scene.start_poses[0].position.x + 0.5;
    let boxed = run_with(Some(small));
    assert_ne!(trajectory(&default), trajectory(&boxed));
}

#[test]
fn a_resumed_bench_refuses_episodes_of_other_weights_settings_or_ground_truth() {
    use scage::jobs::bench::{BenchRequest, run as run_bench_job};
    let ctx = common::gpu();
    let dir = common::tempdir();
    let file = dir.path().join("suite.json");
    std::fs::write(
        &file,
        r#"{"name": "t", "scenes": [{"scene": "proc:tiny", "step_budget": 3}]}"#,
    )
    .unwrap();
    let req = BenchRequest {
        suite: file.to_str().unwrap().into(),
        policies: "scage".into(),
        ablations: false,
        starts: 1,
        runs: 1,
        steps: Some(3),
        shard: Some("0/1".into()),
        out: dir.path().join("bench"),
        mixed_versions: false,
    };
    assert_eq!(run_bench_job(&ctx, &req, || Ok(model())).unwrap().ran, 1);
    // The same weights resume: nothing left to run.
    let again = run_bench_job(&ctx, &req, || Ok(model())).unwrap();
    assert_eq!((again.ran, again.already_done), (0, 1));
    // The same network as a two-member ensemble is other weights: refused,
    // naming the finished episode's file.
    let mut ensemble = model();
    ensemble.ensemble.push(ensemble.model.clone());
    let err = run_bench_job(&ctx, &req, || Ok(ensemble))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("episodes") && err.contains(".json") && err.contains("other Δ-Net weights"),
        "{err}"
    );
    // The same label with a setting no label part names: refused, naming
    // the setting, before anything runs.
    std::fs::write(
        &file,
        r#"{"name": "t", "scenes": [{"scene": "proc:tiny", "step_budget": 3}],
            "policy_config": {"scage": {"surface": {"occupied_only": true}}}}"#,
    )
    .unwrap();
    let err = run_bench_job(&ctx, &req, || Ok(model()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(".json") && err.contains("`surface.occupied_only`"),
        "{err}"
    );
    // And the same settings with the GT free space of a cut-away room.
    std::fs::write(
        &file,
        r#"{"name": "t", "scenes": [{"scene": "proc:tiny", "step_budget": 3,
            "free_space": "under-roof"}]}"#,
    )
    .unwrap();
    let err = run_bench_job(&ctx, &req, || Ok(model()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(".json") && err.contains("flood free-space rule"),
        "{err}"
    );
}
