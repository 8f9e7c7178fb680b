//! Real sensor logs (`logs`): each loader puts a known pixel where its pose
//! says, rejects each kind of bad input with one line naming the file, and
//! the Redwood sequence from `../shared` maps on the GPU exactly as its CPU
//! twin back-projects and integrates the same frames.

mod common;

use std::path::Path;

use glam::Vec3;
use scage::export::depth_png::write_depth_png;
use scage::jobs::log_map::{LogMapJob, map_log};
use scage::logs::{self, FrameSource, LogFormat, LogOptions};
use scage::map::{CpuVoxelMap, MapConfig};
use scage::scene::load::UpAxis;
use scage::sensor::back_project::{back_project_cpu, valid_points};

/// Reading options for a log whose world is Y-up (ICL-NUIM, Redwood's living room).
fn y_up() -> LogOptions {
    LogOptions {
        world_from_log: UpAxis::Y.world_from_file(),
        ..Default::default()
    }
}

/// Default map settings, every frame, outputs in `out`.
fn map_job(out: &Path) -> LogMapJob {
    LogMapJob {
        map: MapConfig::default(),
        stride: 1,
        max_frames: None,
        out_dir: out.to_path_buf(),
        depth_align: None,
    }
}

/// A 4×3 depth image with one return: 2.0 m at pixel (u 3, v 1).
fn one_return() -> Vec<f32> {
    let mut d = vec![0.0; 12];
    d[4 + 3] = 2.0;
    d
}

/// Where that return must land: intrinsics fx = fy = 2, cx = 1.5, cy = 1.0
/// (OpenCV), camera at (1, 2, 3) with the world's axes: the ray through the
/// centre of pixel (3, 1) is ((3 − 1.5)/2, (1 − 1)/2, 1), times 2 m.
const EXPECTED: Vec3 = Vec3::new(1.0 + 1.5, 2.0, 3.0 + 2.0);

fn write_redwood(dir: &Path, poses: usize, units: f32) {
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    for i in 0..poses.max(1) {
        let p = dir.join(format!("depth/{i:05}.png"));
        write_depth_png(&p, 4, 3, &one_return(), units).unwrap();
    }
    let mut log = String::new();
    for i in 0..poses {
        log += &format!("{i} {i} {}\n1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n", i + 1);
    }
    std::fs::write(dir.join("trajectory.log"), log).unwrap();
    std::fs::write(
        dir.join("camera_test.json"),
        r#"{"width": 4, "height": 3, "intrinsic_matrix": [2, 0, 0, 0, 2, 0, 1.5, 1.0, 1]}"#,
    )
    .unwrap();
}

fn write_tum(dir: &Path) {
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    write_depth_png(&dir.join("depth/10.000.png"), 4, 3, &one_return(), 5000.0).unwrap();
    std::fs::write(
        dir.join("depth.txt"),
        "# depth maps\n10.000 depth/10.000.png\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("groundtruth.txt"),
        "# timestamp tx ty tz qx qy qz qw\n9.990 1 2 3 0 0 0 1\n10.500 9 9 9 0 0 0 1\n",
    )
    .unwrap();
}

fn tum_options() -> LogOptions {
    LogOptions {
        pinhole: Some(logs::intrinsics::Pinhole::parse("2,2,1.5,1.0").unwrap()),
        ..Default::default()
    }
}

fn world_points(source: &dyn FrameSource) -> Vec<Vec3> {
    let frames: Vec<_> = (0..source.len())
        .map(|i| source.frame(i).unwrap().depth().unwrap().clone())
        .collect();
    valid_points(&back_project_cpu(&frames, false).unwrap())
}

#[test]
fn a_known_pixel_lands_where_the_pose_puts_it_in_each_layout() {
    let dir = common::tempdir();
    let red = dir.path().join("redwood");
    write_redwood(&red, 1, 1000.0);
    let source = logs::open(&red, None, &LogOptions::default()).unwrap();
    assert!(source.describe().contains("Redwood"));
    let pts = world_points(source.as_ref());
    assert_eq!(pts.len(), 1);
    assert!((pts[0] - EXPECTED).length() < 1e-4, "{}", pts[0]);

    let tum = dir.path().join("tum");
    write_tum(&tum);
    let source = logs::open(&tum, None, &tum_options()).unwrap();
    assert!(source.describe().contains("TUM"));
    let pts = world_points(source.as_ref());
    assert_eq!(
        pts.len(),
        1,
        "the 10.5 s pose is 0.5 s away: one frame, one pose"
    );
    assert!((pts[0] - EXPECTED).length() < 1e-4, "{}", pts[0]);

    // A Y-up log: the log's +Y becomes the world's +Z.
    let y_up = y_up();
    let source = logs::open(&red, Some(LogFormat::Redwood), &y_up).unwrap();
    let p = world_points(source.as_ref())[0];
    let want = UpAxis::Y.world_from_file() * EXPECTED;
    assert!((p - want).length() < 1e-4, "{p} vs {want}");
    assert_eq!(want.z, EXPECTED.y);
}

/// Opens `dir`, expecting an error whose message contains every `want`.
fn open_error(dir: &Path, format: Option<LogFormat>, opts: &LogOptions, want: &[&str]) {
    let e = match logs::open(dir, format, opts) {
        Ok(s) => match (0..s.len()).try_for_each(|i| s.frame(i).map(|_| ())) {
            Ok(()) => panic!("{} opened and decoded; expected {want:?}", dir.display()),
            Err(e) => e.to_string(),
        },
        Err(e) => e.to_string(),
    };
    for w in want {
        assert!(e.contains(w), "expected {w:?} in: {e}");
    }
    assert!(!e.contains('\n'), "one line: {e}");
}

#[test]
fn bad_redwood_folders_get_one_line_naming_the_file() {
    let root = common::tempdir();
    let opts = LogOptions::default();
    let case = |name: &str| {
        let d = root.path().join(name);
        write_redwood(&d, 2, 1000.0);
        d
    };
    let d = root.path().join("empty");
    std::fs::create_dir_all(&d).unwrap();
    open_error(&d, None, &opts, &["not a known layout"]);
    open_error(&d, Some(LogFormat::Redwood), &opts, &["depth", "missing"]);

    let d = case("no_log");
    std::fs::remove_file(d.join("trajectory.log")).unwrap();
    open_error(&d, Some(LogFormat::Redwood), &opts, &["no .log trajectory"]);

    let d = case("count");
    std::fs::write(d.join("depth/00002.png"), b"").unwrap();
    open_error(
        &d,
        None,
        &opts,
        &["trajectory.log", "2 poses for 3 depth images"],
    );

    // The first pose row, edited.
    let edit_first_row = |d: &Path, row: &str| {
        let log = std::fs::read_to_string(d.join("trajectory.log")).unwrap();
        std::fs::write(d.join("trajectory.log"), log.replacen("1 0 0 1", row, 1)).unwrap();
    };
    let d = case("nan");
    edit_first_row(&d, "1 0 0 NaN");
    open_error(&d, None, &opts, &["trajectory.log", "NaN"]);

    let d = case("not_rigid");
    edit_first_row(&d, "2 0 0 1");
    open_error(&d, None, &opts, &["frame 0", "not a rigid transform"]);

    let d = case("truncated");
    let png = d.join("depth/00001.png");
    let bytes = std::fs::read(&png).unwrap();
    std::fs::write(&png, &bytes[..bytes.len() / 2]).unwrap();
    open_error(&d, None, &opts, &["00001.png"]);

    let d = case("eight_bit");
    image::GrayImage::new(4, 3)
        .save(d.join("depth/00000.png"))
        .unwrap();
    open_error(&d, None, &opts, &["00000.png", "16-bit"]);

    let d = case("wrong_size");
    write_depth_png(&d.join("depth/00000.png"), 5, 3, &[1.0; 15], 1000.0).unwrap();
    open_error(&d, None, &opts, &["00000.png", "5x3", "4x3"]);

    let d = case("no_camera");
    std::fs::remove_file(d.join("camera_test.json")).unwrap();
    open_error(&d, None, &opts, &["camera*.json", "--intrinsics"]);
}

#[test]
fn bad_tum_folders_get_one_line_naming_the_file() {
    let root = common::tempdir();
    let case = |name: &str| {
        let d = root.path().join(name);
        write_tum(&d);
        d
    };
    let d = case("unmatched");
    std::fs::write(d.join("groundtruth.txt"), "20.0 0 0 0 0 0 0 1\n").unwrap();
    open_error(
        &d,
        None,
        &tum_options(),
        &["depth.txt", "no depth frame has a pose", "--max-time-diff"],
    );

    let d = case("no_gt");
    std::fs::remove_file(d.join("groundtruth.txt")).unwrap();
    open_error(
        &d,
        None,
        &tum_options(),
        &["groundtruth.txt", "missing", "--trajectory"],
    );

    let d = case("bad_line");
    std::fs::write(d.join("depth.txt"), "10.0\n").unwrap();
    open_error(
        &d,
        None,
        &tum_options(),
        &["depth.txt:1", "timestamp depth_file"],
    );

    let d = case("no_intrinsics");
    open_error(
        &d,
        None,
        &LogOptions::default(),
        &["freiburg", "--intrinsics"],
    );

    let d = case("missing_png");
    std::fs::remove_file(d.join("depth/10.000.png")).unwrap();
    open_error(&d, None, &tum_options(), &["10.000.png"]);

    // A folder named after a TUM sensor takes its published calibration.
    let d = root.path().join("rgbd_dataset_freiburg1_xyz");
    write_tum(&d);
    let s = logs::open(&d, None, &LogOptions::default()).unwrap();
    let k = s.frame(0).unwrap().view_intrinsics();
    assert_eq!((k.fx, k.cx), (517.3, 318.6 + 0.5));
}

#[test]
fn the_redwood_sequence_maps_on_the_gpu_as_its_cpu_twin_does() {
    let Some(dir) = common::shared_real("redwood_livingroom_rgbd") else {
        return;
    };
    let opts = y_up();
    let source = logs::open(&dir, None, &opts).unwrap();
    assert_eq!(source.len(), 5);
    let out = common::tempdir();
    let job = map_job(out.path());
    let ctx = common::gpu();
    let (gpu, summary) = map_log(&ctx, source.as_ref(), &job).unwrap();
    for f in [
        "occupied.ply",
        "points.ply",
        "map.bt",
        "topdown.png",
        "metrics.json",
    ] {
        assert!(out.path().join(f).exists(), "{f}");
    }
    assert_eq!(summary.frames, 5);
    assert_eq!(summary.integrate_ms.len(), 5);

    // The CPU twin: back-project the same frames on the CPU and integrate
    // them one by one into the CPU map.
    let mut cpu = CpuVoxelMap::new(MapConfig::default()).unwrap();
    for i in 0..source.len() {
        let f = source.frame(i).unwrap().depth().unwrap().clone();
        let ends = back_project_cpu(std::slice::from_ref(&f), false).unwrap();
        cpu.integrate_frame(&ends, f.world_from_camera.w_axis.truncate())
            .unwrap();
    }
    common::assert_same_map(&gpu.mirror, &cpu);

    // PROVENANCE.txt: the five frames fuse into a 1.5 × 1.6 × 2.6 m cloud
    // (x, y, z of the log's Y-up frame); with --up y its y (1.6 m) is the
    // world's height and its z (2.6 m) the world's y.
    let pts: Vec<Vec3> = cpu.surface_points().iter().map(|p| p.position).collect();
    let lo = pts.iter().fold(Vec3::INFINITY, |a, p| a.min(*p));
    let hi = pts.iter().fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
    let extent = hi - lo;
    assert!(pts.len() > 2_000, "{} P̃ points", pts.len());
    assert!(
        (extent - Vec3::new(1.5, 2.6, 1.6)).abs().max_element() < 0.15,
        "extent {extent} m"
    );
    // The camera looks roughly horizontally: the world's up is the log's +Y.
    let down = (source.frame(0).unwrap().world_from_sensor() * glam::Vec4::Y).truncate();
    assert!(down.z < -0.99, "camera down is world -Z: {down}");
}

#[test]
fn frames_of_a_metric_depth_camera_need_almost_no_alignment() {
    let Some(dir) = common::shared_real("redwood_livingroom_rgbd") else {
        return;
    };
    let source = logs::open(&dir, None, &y_up()).unwrap();
    let out = common::tempdir();
    let job = LogMapJob {
        depth_align: Some(scage::map::depth_align::DepthAlignConfig::default()),
        ..map_job(out.path())
    };
    let ctx = common::gpu();
    let (_, summary) = map_log(&ctx, source.as_ref(), &job).unwrap();
    let scales = &summary.depth_scales;
    eprintln!("alignment factors: {scales:?}");
    assert_eq!(scales.len(), 5);
    // The first frame has no map to align to.
    assert_eq!(scales[0], None);
    // The later ones see the room the first mapped; a depth camera's
    // scale is right, so each moves by a fraction of a per cent.
    let aligned: Vec<f32> = scales.iter().flatten().copied().collect();
    assert!(aligned.len() >= 3, "{scales:?}");
    assert!(
        aligned.iter().all(|f| (f - 1.0).abs() < 0.005),
        "{scales:?}"
    );
    let on_disk: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("metrics.json")).unwrap()).unwrap();
    assert_eq!(on_disk["depth_scales"].as_array().map(Vec::len), Some(5));
    // Without the flag the field is not written.
    let plain = common::tempdir();
    map_log(&ctx, source.as_ref(), &map_job(plain.path())).unwrap();
    let on_disk: serde_json::Value =
        serde_json::from_slice(&std::fs::read(plain.path().join("metrics.json")).unwrap()).unwrap();
    assert!(on_disk.get("depth_scales").is_none());
}

#[test]
fn the_redwood_sequence_gets_an_anomaly_map_and_next_views() {
    use scage::anomaly::backend::{NnBackend, choose_device};
    use scage::anomaly::chunks::{AnomalyScorer, ScoreConfig};
    use scage::jobs::anomalies::log_anomalies;
    use scage::jobs::next_view::{NextViewJob, next_view};
    use scage::policy::registry::{LoadedModel, PolicyConfigs};
    use scage::policy::{PolicyKind, PolicySpec};

    let Some(dir) = common::shared_real("redwood_livingroom_rgbd") else {
        return;
    };
    let opts = y_up();
    let source = logs::open(&dir, None, &opts).unwrap();
    let ctx = common::gpu();
    let out = common::tempdir();
    let log_job = map_job(out.path());

    // Anomalies, splatted into the log's first and last camera views.
    let (map, _) = map_log(&ctx, source.as_ref(), &log_job).unwrap();
    let device = choose_device(None, NnBackend::Flex).unwrap();
    let (model, meta) = scage::anomaly::default_weights::load(&device.device).unwrap();
    let mut scorer = AnomalyScorer::new(model, meta, device, ScoreConfig::default());
    let a = log_anomalies(
        &map,
        source.as_ref(),
        &[0, 4],
        &mut scorer,
        &Default::default(),
        None,
        out.path(),
    )
    .unwrap();
    assert_eq!(a.points, map.mirror.surface_points().len());
    assert!(
        a.raw_delta_max_m > 0.0 && a.anomalous_fraction > 0.0,
        "{a:?}"
    );
    for f in [
        "anomaly.ply",
        "anomaly_view_000.png",
        "anomaly_view_001.png",
        "scores.json",
    ] {
        assert!(out.path().join(f).exists(), "{f}");
    }

    // One planning iteration per policy on the same map.
    let loaded = LoadedModel::load(None, NnBackend::Flex, None).unwrap();
    for kind in [PolicyKind::Frontier, PolicyKind::Nbvp, PolicyKind::Scage] {
        let episode = scage::episode::EpisodeConfig::default();
        let job = NextViewJob {
            log: log_job.clone(),
            policy: PolicySpec {
                kind,
                ..PolicySpec::parse("scage").unwrap()
            },
            configs: PolicyConfigs::default(),
            robot: episode.robot,
            clearance_margin_m: episode.clearance_margin_m,
            explore_box: None,
            height_band_m: None,
            seed: 1,
        };
        let s = next_view(&ctx, source.as_ref(), Some(&loaded), &job).unwrap();
        assert!(out.path().join("next_view.png").exists());
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.path().join("next_view.json")).unwrap())
                .unwrap();
        assert_eq!(json["policy"], s.policy);
        // The robot stands where the last frame was taken.
        let last = source
            .frame(4)
            .unwrap()
            .world_from_sensor()
            .w_axis
            .truncate();
        assert!(s.robot.position.distance(last) < 1e-5);
        let (lo, hi) = s.height_band_m;
        assert!(lo < s.robot.position.z && s.robot.position.z < hi);
        match kind {
            PolicyKind::Scage => {
                // Too little is known free around five frames from one spot for
                // the paper's views: the funnel says where every view went.
                let funnel = json["policy_stats"]["funnel"].as_array().unwrap();
                assert!(!funnel.is_empty());
                assert!(funnel[0]["clusters"].as_u64().unwrap() >= 1, "{funnel:?}");
                let u: Vec<f64> = s.ranked.iter().map(|r| r.utility).collect();
                assert!(u.windows(2).all(|w| w[0] >= w[1]), "best first: {u:?}");
            }
            _ => {
                let c = s
                    .chosen
                    .as_ref()
                    .unwrap_or_else(|| panic!("{kind:?} found no view"));
                let b = scage::geom::Aabb::new(
                    Vec3::from_array(s.explore_box_min),
                    Vec3::from_array(s.explore_box_max),
                );
                assert!(b.expanded(1e-3).contains(c.pose.position), "{:?}", c.pose);
                // The map next-view planned on has the robot's body cleared;
                // every vertex of the path to the chosen view is in known-free
                // space of that map (the robot sphere may reach the unknown:
                // a frontier goal sits at its edge).
                let (mut m, _) = map_log(&ctx, source.as_ref(), &log_job).unwrap();
                let r = episode.robot.radius_m + 2.0 * 0.05;
                let ends = scage::episode::planning::body_free_ray_ends(last, r);
                m.integrate_ray_ends(&ctx, &ends, &[last]).unwrap();
                for p in &c.path {
                    assert_eq!(m.mirror.state_at(*p), scage::map::VoxelState::Free, "{p}");
                }
                assert_eq!(c.path.first().copied(), Some(s.robot.position));
            }
        }
    }
}

/// Writes `points` as a PCD (x y z F32 and an `intensity` field before z,
/// so the reader must find z by name) with the sensor at `viewpoint`.
fn write_pcd(path: &Path, points: &[[f32; 3]], viewpoint: [f64; 3], kind: pcd_rs::DataKind) {
    use pcd_rs::{DynRecord, Field, Schema, ValueKind, WriterInit};
    let schema = Schema::from_iter([
        ("x", ValueKind::F32, 1),
        ("y", ValueKind::F32, 1),
        ("intensity", ValueKind::U8, 1),
        ("z", ValueKind::F32, 1),
    ]);
    let mut w = WriterInit {
        width: points.len() as u64,
        height: 1,
        viewpoint: pcd_rs::ViewPoint {
            tx: viewpoint[0],
            ty: viewpoint[1],
            tz: viewpoint[2],
            ..Default::default()
        },
        data_kind: kind,
        schema: Some(schema),
        version: None,
    }
    .create(path)
    .unwrap();
    for p in points {
        w.push(&DynRecord(vec![
            Field::F32(vec![p[0]]),
            Field::F32(vec![p[1]]),
            Field::U8(vec![7]),
            Field::F32(vec![p[2]]),
        ]))
        .unwrap();
    }
    w.finish().unwrap();
}

fn cloud(frame: &logs::LogFrame) -> (Vec3, Vec<Vec3>) {
    match &frame.data {
        logs::FrameData::Points {
            world_from_sensor,
            points,
            ..
        } => (world_from_sensor.w_axis.truncate(), points.clone()),
        other => panic!("expected points, got {other:?}"),
    }
}

#[test]
fn pcd_clouds_in_every_encoding_keep_their_points_and_viewpoint() {
    let dir = common::tempdir();
    // A NaN point (a hole of an organised cloud) and one 9 m away are skipped.
    let pts = [
        [1.5, 2.0, 3.5],
        [f32::NAN, 0.0, 0.0],
        [2.0, 2.5, 3.0],
        [10.0, 2.0, 3.0],
    ];
    for (name, kind) in [
        ("a_ascii.pcd", pcd_rs::DataKind::Ascii),
        ("b_binary.pcd", pcd_rs::DataKind::Binary),
        ("c_compressed.pcd", pcd_rs::DataKind::BinaryCompressed),
    ] {
        let p = dir.path().join(name);
        write_pcd(&p, &pts, [1.0, 2.0, 3.0], kind);
        let source = logs::open(&p, None, &LogOptions::default()).unwrap();
        assert_eq!(source.len(), 1);
        let (origin, got) = cloud(&source.frame(0).unwrap());
        assert_eq!(origin, Vec3::new(1.0, 2.0, 3.0), "{name}");
        assert_eq!(
            got,
            vec![Vec3::new(1.5, 2.0, 3.5), Vec3::new(2.0, 2.5, 3.0)],
            "{name}"
        );
    }
    // The folder is a log of three frames in name order; Y-up rotates points and sensor.
    let y_up = y_up();
    let source = logs::open(dir.path(), None, &y_up).unwrap();
    assert_eq!(source.len(), 3);
    let (origin, got) = cloud(&source.frame(2).unwrap());
    let r = UpAxis::Y.world_from_file();
    assert!((origin - r * Vec3::new(1.0, 2.0, 3.0)).length() < 1e-6);
    assert!((got[0] - r * Vec3::new(1.5, 2.0, 3.5)).length() < 1e-6);

    // Truncated data and a cloud without z are one line naming the file.
    let p = dir.path().join("b_binary.pcd");
    let bytes = std::fs::read(&p).unwrap();
    let cut = common::tempdir();
    let q = cut.path().join("cut.pcd");
    std::fs::write(&q, &bytes[..bytes.len() - 10]).unwrap();
    open_error(&q, None, &LogOptions::default(), &["cut.pcd"]);
    let text = "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n1 2\n";
    let q = cut.path().join("flat.pcd");
    std::fs::write(&q, text).unwrap();
    open_error(&q, None, &LogOptions::default(), &["flat.pcd", "'z'"]);
}

#[test]
fn ply_points_need_a_sensor_origin_and_map_as_the_cpu_twin_does() {
    let dir = common::tempdir();
    let p = dir.path().join("cloud.ply");
    let pts: Vec<Vec3> = (0..200)
        .map(|i| {
            Vec3::new(
                2.0,
                (i % 20) as f32 * 0.05 - 0.5,
                (i / 20) as f32 * 0.05 + 0.5,
            )
        })
        .collect();
    scage::export::ply::write_points_ply(&p, &pts, None).unwrap();
    open_error(
        &p,
        None,
        &LogOptions::default(),
        &["cloud.ply", "--sensor-origin"],
    );
    let opts = LogOptions {
        sensor_origin: Some(Vec3::new(0.0, 0.0, 1.0)),
        ..Default::default()
    };
    let source = logs::open(&p, None, &opts).unwrap();
    let frame = source.frame(0).unwrap();
    let (origin, got) = cloud(&frame);
    assert_eq!(origin, Vec3::new(0.0, 0.0, 1.0));
    assert_eq!(got.len(), 200);

    // The GPU map of the cloud equals the CPU twin's integration of the same rays.
    let ctx = common::gpu();
    let out = common::tempdir();
    let job = map_job(out.path());
    let (gpu, summary) = map_log(&ctx, source.as_ref(), &job).unwrap();
    let mut cpu = CpuVoxelMap::new(MapConfig::default()).unwrap();
    let ends: Vec<glam::Vec4> = got
        .iter()
        .map(|p| p.extend(scage::sensor::back_project::RAY_HIT))
        .collect();
    cpu.integrate_frame(&ends, origin).unwrap();
    common::assert_same_map(&gpu.mirror, &cpu);
    assert!(summary.occupied_voxels > 50 && summary.free_voxels > summary.occupied_voxels);
}

#[test]
fn following_a_growing_log_builds_the_map_of_the_finished_log() {
    use scage::jobs::log_map::{FollowOptions, follow_log};
    let Some(src) = common::shared_real("redwood_livingroom_rgbd") else {
        return;
    };
    let live = common::tempdir();
    let dir = live.path().to_path_buf();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    std::fs::copy(
        src.join("camera_primesense.json"),
        dir.join("camera_primesense.json"),
    )
    .unwrap();
    let trajectory = std::fs::read_to_string(src.join("trajectory.log")).unwrap();
    let pose_blocks: Vec<String> = trajectory
        .lines()
        .collect::<Vec<_>>()
        .chunks(5)
        .map(|c| c.join("\n") + "\n")
        .collect();
    // Another process appends a frame every 0.2 s, each file written and
    // then renamed into place (as a recorder should).
    let writer = {
        let (src, dir) = (src.clone(), dir.clone());
        std::thread::spawn(move || {
            let mut log = String::new();
            for (i, block) in pose_blocks.iter().enumerate() {
                std::thread::sleep(std::time::Duration::from_millis(200));
                let name = format!("{i:05}.png");
                let tmp = dir.join(format!("depth/.{name}.tmp"));
                std::fs::copy(src.join("depth").join(&name), &tmp).unwrap();
                std::fs::rename(&tmp, dir.join("depth").join(&name)).unwrap();
                log += block;
                std::fs::write(dir.join(".trajectory.tmp"), &log).unwrap();
                std::fs::rename(dir.join(".trajectory.tmp"), dir.join("trajectory.log")).unwrap();
            }
        })
    };
    let opts = y_up();
    let out = common::tempdir();
    let job = map_job(out.path());
    let ctx = common::gpu();
    let open = || logs::open(&dir, Some(LogFormat::Redwood), &opts);
    let follow = FollowOptions {
        poll_s: 0.05,
        idle_s: Some(1.5),
    };
    let mut updates = Vec::new();
    let s = follow_log(&ctx, &open, &job, &follow, &mut |s| updates.push(s.frames)).unwrap();
    writer.join().unwrap();
    assert_eq!(s.frames, 5);
    assert!(
        updates.len() >= 2,
        "the outputs were rewritten as frames came: {updates:?}"
    );
    assert!(updates.windows(2).all(|w| w[0] < w[1]), "{updates:?}");
    let on_disk: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.path().join("metrics.json")).unwrap()).unwrap();
    assert_eq!(on_disk["frames"], 5);

    // The same map as the finished log mapped at once: the outputs agree
    // byte for byte.
    let whole = common::tempdir();
    let full = logs::open(&dir, None, &opts).unwrap();
    let at_once = LogMapJob {
        out_dir: whole.path().to_path_buf(),
        ..job.clone()
    };
    map_log(&ctx, full.as_ref(), &at_once).unwrap();
    for f in ["points.ply", "occupied.ply", "map.bt"] {
        let a = std::fs::read(out.path().join(f)).unwrap();
        let b = std::fs::read(whole.path().join(f)).unwrap();
        assert!(a == b, "{f} differs between following and mapping at once");
    }
}

mod bag_tests {
    use std::collections::BTreeMap;

    use glam::{DMat4, Mat3, Mat4, Vec3};
    use mcap::records::MessageHeader;
    use scage::logs::bag::{
        CAMERA_INFO, CameraInfo, Header, IMAGE, Image, Quaternion, TF_MESSAGE, TfMessage, Time,
        Transform, TransformStamped, Vector3, encode_cdr,
    };
    use scage::logs::{self, LogOptions};

    use super::*;

    const DEPTH: &str = "/camera/depth/image_rect_raw";

    /// Two optical-frame camera poses whose rotations have quaternion
    /// components in {0, ±0.5} and positions on a 1/8 m grid, so that the tf
    /// chain (f64) and a Redwood trajectory (text) give the same bits.
    fn poses() -> [Mat4; 2] {
        let look_x = Mat3::from_cols(-Vec3::Y, -Vec3::Z, Vec3::X);
        let look_neg_x = Mat3::from_cols(Vec3::Y, -Vec3::Z, -Vec3::X);
        [
            Mat4::from_mat3_translation(look_x, Vec3::new(1.25, 1.5, 1.125)),
            Mat4::from_mat3_translation(look_neg_x, Vec3::new(3.0, 1.75, 1.25)),
        ]
    }

    /// Depth of `proc:tiny` from `poses()`, 64×48, quantised to millimetres.
    fn frames() -> (Vec<Vec<u16>>, scage::sensor::camera::Intrinsics) {
        let scene = scage::scene::Scene::load("proc:tiny", &Default::default()).unwrap();
        let bvh = scage::scene::bvh::FlatBvh::build(&scene.mesh).unwrap();
        // OpenCV cx = 31.5, cy = 23.5 → scage 32, 24.
        let k = scage::sensor::camera::Intrinsics {
            width: 64,
            height: 48,
            fx: 40.0,
            fy: 40.0,
            cx: 32.0,
            cy: 24.0,
            max_depth_m: 5.0,
        };
        let rendered = scage::sim::render_cpu::render_depth_cpu(&bvh, &k, &poses()).unwrap();
        let mm = rendered
            .iter()
            .map(|f| scage::export::depth_png::depth_to_units(&f.depth_m, 1000.0))
            .collect();
        (mm, k)
    }

    fn header(t: f64, frame: &str) -> Header {
        Header {
            stamp: Time {
                sec: t.floor() as i32,
                nanosec: ((t - t.floor()) * 1e9).round() as u32,
            },
            frame_id: frame.to_string(),
        }
    }

    fn transform(m: DMat4) -> Transform {
        let (_, q, t) = m.to_scale_rotation_translation();
        Transform {
            translation: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        }
    }

    struct BagSpec {
        encoding: &'static str,
        with_info: bool,
        depth_schema: &'static str,
        /// zstd chunks (mcap's default) or none.
        compressed: bool,
    }

    impl Default for BagSpec {
        fn default() -> Self {
            Self {
                encoding: "16UC1",
                with_info: true,
                depth_schema: IMAGE,
                compressed: true,
            }
        }
    }

    /// A rosbag2-style MCAP: depth on DEPTH, CameraInfo beside it, /tf_static
    /// map → base_link and /tf base_link → camera_optical per frame.
    fn write_bag(path: &Path, spec: &BagSpec) {
        let (mm, _) = frames();
        let compression = spec.compressed.then_some(mcap::Compression::Zstd);
        let options = mcap::WriteOptions::new().compression(compression);
        let mut w = mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), options).unwrap();
        let none = BTreeMap::new();
        let channel = |w: &mut mcap::Writer<_>, schema: &str, topic: &str| {
            let s = w.add_schema(schema, "ros2msg", b"").unwrap();
            w.add_channel(s, topic, "cdr", &none).unwrap()
        };
        let depth = channel(&mut w, spec.depth_schema, DEPTH);
        let info = channel(&mut w, CAMERA_INFO, "/camera/depth/camera_info");
        let tf = channel(&mut w, TF_MESSAGE, "/tf");
        let tf_static = channel(&mut w, TF_MESSAGE, "/tf_static");
        let mut seq = 0;
        let mut put = |w: &mut mcap::Writer<_>, ch: u16, t: f64, data: Vec<u8>| {
            seq += 1;
            let ns = (t * 1e9) as u64;
            let h = MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: ns,
                publish_time: ns,
            };
            w.write_to_known_channel(&h, &data).unwrap();
        };
        let base = DMat4::from_translation(glam::DVec3::new(0.5, 0.25, 0.0));
        let statics = TfMessage {
            transforms: vec![TransformStamped {
                header: header(0.0, "map"),
                child_frame_id: "base_link".into(),
                transform: transform(base),
            }],
        };
        put(&mut w, tf_static, 0.0, encode_cdr(&statics));
        for (i, (pose, depth_mm)) in poses().iter().zip(&mm).enumerate() {
            let t = 10.0 + i as f64 * 0.5;
            let base_from_camera = base.inverse() * pose.as_dmat4();
            let link = TfMessage {
                transforms: vec![TransformStamped {
                    header: header(t, "base_link"),
                    child_frame_id: "camera_optical".into(),
                    transform: transform(base_from_camera),
                }],
            };
            put(&mut w, tf, t - 0.005, encode_cdr(&link));
            if spec.with_info {
                let info_msg = CameraInfo {
                    header: header(t, "camera_optical"),
                    height: 48,
                    width: 64,
                    distortion_model: "plumb_bob".into(),
                    d: vec![0.0; 5],
                    k: [40.0, 0.0, 31.5, 0.0, 40.0, 23.5, 0.0, 0.0, 1.0],
                    ..Default::default()
                };
                put(&mut w, info, t, encode_cdr(&info_msg));
            }
            let image = Image {
                header: header(t, "camera_optical"),
                height: 48,
                width: 64,
                encoding: spec.encoding.into(),
                is_bigendian: 0,
                step: 128,
                data: depth_mm.iter().flat_map(|d| d.to_le_bytes()).collect(),
            };
            put(&mut w, depth, t, encode_cdr(&image));
        }
        w.finish().unwrap();
        std::fs::write(path, w.into_inner().into_inner()).unwrap();
    }

    /// The fuzz seeds of `fuzz_mcap`: the good bag with zstd and with
    /// uncompressed chunks.
    pub fn write_seed_bags(dir: &Path) {
        write_bag(&dir.join("two_frames_zstd.mcap"), &BagSpec::default());
        let plain = BagSpec {
            compressed: false,
            ..Default::default()
        };
        write_bag(&dir.join("two_frames_plain.mcap"), &plain);
    }

    /// The same frames as a Redwood folder.
    fn write_redwood_copy(dir: &Path) {
        let (mm, _) = frames();
        std::fs::create_dir_all(dir.join("depth")).unwrap();
        let mut log = String::new();
        for (i, (pose, depth_mm)) in poses().iter().zip(&mm).enumerate() {
            let m: Vec<f32> = depth_mm.iter().map(|d| *d as f32 / 1000.0).collect();
            write_depth_png(&dir.join(format!("depth/{i:05}.png")), 64, 48, &m, 1000.0).unwrap();
            log += &format!("{i} {i} {}\n", i + 1);
            let r = pose.transpose().to_cols_array_2d();
            for row in r {
                log += &format!("{} {} {} {}\n", row[0], row[1], row[2], row[3]);
            }
        }
        std::fs::write(dir.join("trajectory.log"), log).unwrap();
        std::fs::write(
            dir.join("camera.json"),
            r#"{"width": 64, "height": 48, "intrinsic_matrix": [40, 0, 0, 0, 40, 0, 31.5, 23.5, 1]}"#,
        )
        .unwrap();
    }

    fn map_of(source: &dyn logs::FrameSource) -> scage::map::GpuVoxelMap {
        let out = common::tempdir();
        let job = map_job(out.path());
        map_log(&common::gpu(), source, &job).unwrap().0
    }

    #[test]
    fn a_bag_with_depth_and_tf_maps_as_the_same_frames_in_a_redwood_folder() {
        let dir = common::tempdir();
        let bag = dir.path().join("run.mcap");
        write_bag(&bag, &BagSpec::default());
        let source = logs::open(&bag, None, &LogOptions::default()).unwrap();
        assert_eq!(source.len(), 2);
        assert!(
            source.describe().contains(DEPTH),
            "the only Image topic is found"
        );
        for (i, want) in poses().iter().enumerate() {
            let got = source.frame(i).unwrap().world_from_sensor();
            assert!(got.abs_diff_eq(*want, 0.0), "frame {i}: {got} vs {want}");
        }
        let red = dir.path().join("redwood");
        write_redwood_copy(&red);
        let redwood = logs::open(&red, None, &LogOptions::default()).unwrap();
        let (a, b) = (map_of(source.as_ref()), map_of(redwood.as_ref()));
        common::assert_same_map(&a.mirror, &b.mirror);
        assert!(a.mirror.counts().1 > 100, "the frames saw surfaces");
        // Uncompressed chunks give the same frames.
        let plain = dir.path().join("plain.mcap");
        write_bag(
            &plain,
            &BagSpec {
                compressed: false,
                ..Default::default()
            },
        );
        let plain = logs::open(&plain, None, &LogOptions::default()).unwrap();
        assert_eq!(plain.frame(1).unwrap().data, source.frame(1).unwrap().data);
        // A rosbag2 folder holding the file opens too.
        let folder = dir.path().join("rosbag2_run");
        std::fs::create_dir_all(&folder).unwrap();
        std::fs::copy(&bag, folder.join("run_0.mcap")).unwrap();
        assert_eq!(
            logs::open(&folder, None, &LogOptions::default())
                .unwrap()
                .len(),
            2
        );
    }

    #[test]
    fn bad_bags_get_one_line_naming_the_file_and_the_problem() {
        let dir = common::tempdir();
        let opts = LogOptions::default();
        let case = |name: &str, spec: BagSpec| {
            let p = dir.path().join(format!("{name}.mcap"));
            write_bag(&p, &spec);
            p
        };
        let p = case(
            "rgb",
            BagSpec {
                encoding: "rgb8",
                ..Default::default()
            },
        );
        open_error(&p, None, &opts, &["rgb.mcap", "\"rgb8\"", "16UC1"]);
        let p = case(
            "no_info",
            BagSpec {
                with_info: false,
                ..Default::default()
            },
        );
        open_error(
            &p,
            None,
            &opts,
            &["no_info.mcap", "CameraInfo", "--intrinsics"],
        );
        let p = case(
            "schema",
            BagSpec {
                depth_schema: "sensor_msgs/msg/CompressedImage",
                ..Default::default()
            },
        );
        open_error(
            &p,
            None,
            &LogOptions {
                depth_topic: Some(DEPTH.into()),
                ..Default::default()
            },
            &["schema.mcap", "CompressedImage", IMAGE],
        );
        let good = case("good", BagSpec::default());
        let wrong_world = LogOptions {
            tf_world_frame: "odom".into(),
            ..Default::default()
        };
        open_error(&good, None, &wrong_world, &["good.mcap", "/tf from odom"]);
        let missing = LogOptions {
            depth_topic: Some("/nope".into()),
            ..Default::default()
        };
        open_error(&good, None, &missing, &["good.mcap", "/nope"]);
        // Truncated and flipped bytes: errors, never panics.
        let bytes = std::fs::read(&good).unwrap();
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        open_error(&cut, None, &opts, &["cut.mcap"]);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let fuzz = dir.path().join("fuzz.mcap");
        for _ in 0..200 {
            let mut b = bytes.clone();
            for _ in 0..4 {
                let i = rand::Rng::random_range(&mut rng, 0..b.len());
                b[i] = rand::Rng::random(&mut rng);
            }
            std::fs::write(&fuzz, &b).unwrap();
            if let Err(e) = logs::open(&fuzz, None, &opts)
                .and_then(|s| (0..s.len()).try_for_each(|i| s.frame(i).map(|_| ())))
            {
                assert!(e.to_string().contains("fuzz.mcap"), "{e}");
            }
        }
    }
}

/// The fuzz targets' seeds (`fuzz/seeds/fuzz_pcd`, `fuzz/seeds/fuzz_mcap`)
/// are valid logs, so fuzzing starts from inputs that reach the frame
/// decoders. `SCAGE_WRITE_FUZZ_SEEDS=1` rewrites them first from the
/// writers these tests use (pcd-rs, and the bag of `bag_tests`).
mod fuzz_seeds {
    use std::path::{Path, PathBuf};

    use scage::logs::bag::BagLog;
    use scage::logs::points::read_pcd;
    use scage::logs::{FrameSource, LogOptions};

    fn seeds(target: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fuzz/seeds")
            .join(target)
    }

    fn write_pcd(path: &Path, kind: pcd_rs::DataKind) {
        use pcd_rs::{DynRecord, Field, Schema, ValueKind, WriterInit};
        let schema = Schema::from_iter([
            ("x", ValueKind::F32, 1),
            ("y", ValueKind::F32, 1),
            ("z", ValueKind::F32, 1),
        ]);
        let mut w = WriterInit {
            width: 16,
            height: 1,
            viewpoint: Default::default(),
            data_kind: kind,
            schema: Some(schema),
            version: None,
        }
        .create(path)
        .unwrap();
        for i in 0..16 {
            let v = i as f32 * 0.1;
            w.push(&DynRecord(vec![
                Field::F32(vec![v]),
                Field::F32(vec![1.0]),
                Field::F32(vec![-v]),
            ]))
            .unwrap();
        }
        w.finish().unwrap();
    }

    /// fuzz_pcd's first crash (2026-12-18): binary_compressed with POINTS 32
    /// but WIDTH 16 × HEIGHT 1 made pcd-rs slice past its data. Now one line
    /// naming the file, before pcd-rs reads the data.
    #[test]
    fn a_pcd_whose_points_are_not_width_times_height_is_refused() {
        refused_pcd(
            "pcd_points_not_width_times_height.pcd",
            &["POINTS 32", "16 × 1"],
        );
    }

    /// Reads the fuzz input `name` of `tests/data/fuzz/` and checks it is
    /// refused with an error naming the file and saying each of `says`.
    fn refused_pcd(name: &str, says: &[&str]) {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/fuzz")
            .join(name);
        let err = read_pcd(&p).unwrap_err().to_string();
        assert!(err.contains(name), "{err}");
        for s in says {
            assert!(err.contains(s), "{s:?} missing: {err}");
        }
    }

    /// fuzz_pcd's second crash (2026-12-18): binary_compressed data whose
    /// uncompressed size (192 bytes) is not POINTS × the point's bytes
    /// (16 × 16) made pcd-rs slice past the decompressed data. Now one line
    /// naming the file and both sizes, before pcd-rs reads the data.
    #[test]
    fn a_pcd_whose_compressed_data_has_the_wrong_uncompressed_size_is_refused() {
        refused_pcd(
            "pcd_compressed_size_not_points_times_fields.pcd",
            &["192 bytes uncompressed", "make 256"],
        );
    }

    /// fuzz_mcap's first crash (2026-12-18): a mutated bag whose record
    /// inside a zstd chunk declares 6.7e17 bytes made the mcap reader
    /// reserve that much and abort the process. Now one line naming the file.
    #[test]
    fn a_bag_whose_record_in_a_chunk_declares_an_impossible_length_is_refused() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/fuzz/mcap_record_length_in_chunk.mcap");
        let bytes = std::fs::read(&p).unwrap();
        let Err(err) = BagLog::parse(&bytes, &p, &LogOptions::default()) else {
            panic!("a corrupt bag must be refused");
        };
        let err = err.to_string();
        assert!(
            err.contains("mcap_record_length_in_chunk.mcap") && err.contains("record"),
            "{err}"
        );
    }

    /// fuzz_mcap's second crash (2026-12-18): an attachment record shorter
    /// than its header made the mcap crate's `parse_record` slice past its
    /// end and panic. The reader now parses only the records a bag's frames
    /// need; this one fails on what follows, with one line naming the file.
    #[test]
    fn a_bag_with_a_short_attachment_record_is_refused_without_a_panic() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data/fuzz/mcap_short_attachment.mcap");
        let bytes = std::fs::read(&p).unwrap();
        let parsed = std::panic::catch_unwind(|| {
            BagLog::parse(&bytes, &p, &LogOptions::default()).map(|_| ())
        });
        let Ok(Err(err)) = parsed else {
            panic!("expected an error, got {parsed:?}");
        };
        let err = err.to_string();
        assert!(err.contains("mcap_short_attachment.mcap"), "{err}");
    }

    #[test]
    fn the_fuzz_seeds_are_valid_logs() {
        if std::env::var_os("SCAGE_WRITE_FUZZ_SEEDS").is_some() {
            let pcd = seeds("fuzz_pcd");
            std::fs::create_dir_all(&pcd).unwrap();
            for (name, kind) in [
                ("ascii", pcd_rs::DataKind::Ascii),
                ("binary", pcd_rs::DataKind::Binary),
                ("binary_compressed", pcd_rs::DataKind::BinaryCompressed),
            ] {
                write_pcd(&pcd.join(format!("{name}.pcd")), kind);
            }
            let mcap = seeds("fuzz_mcap");
            std::fs::create_dir_all(&mcap).unwrap();
            super::bag_tests::write_seed_bags(&mcap);
        }
        let files = |t: &str| -> Vec<PathBuf> {
            let mut v: Vec<PathBuf> = std::fs::read_dir(seeds(t))
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect();
            v.sort();
            v
        };
        let pcds = files("fuzz_pcd");
        assert_eq!(pcds.len(), 3, "{pcds:?}");
        for p in &pcds {
            let cloud = read_pcd(p).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(cloud.points.len(), 16, "{}", p.display());
        }
        let bags = files("fuzz_mcap");
        assert_eq!(bags.len(), 2, "{bags:?}");
        for b in &bags {
            let bytes = std::fs::read(b).unwrap();
            let log =
                BagLog::parse(&bytes, b, &LogOptions::default()).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(log.len(), 2, "{}", b.display());
            for i in 0..log.len() {
                log.frame(i).unwrap_or_else(|e| panic!("{e}"));
            }
        }
    }
}
