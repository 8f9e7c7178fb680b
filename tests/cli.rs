//! The `scage` binary end to end: outputs exist and are consistent, errors are one line.

mod common;

use std::process::Command;

fn scage(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_scage"))
        .args(args)
        .output()
        .expect("run scage")
}

#[test]
fn render_writes_depth_pngs_points_and_manifest() {
    let dir = common::tempdir();
    let out = dir.path().join("r");
    let o = scage(&[
        "render",
        "--scene",
        "proc:tiny",
        "--width",
        "64",
        "--height",
        "48",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("frames.json")).unwrap()).unwrap();
    let frames = manifest["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 3, "one frame per start pose");
    let (w, h, depth) =
        scage::export::depth_png::read_depth_mm_png(&out.join("frame_000_depth_mm.png")).unwrap();
    assert_eq!((w, h), (64, 48));
    let valid = depth.iter().filter(|d| **d > 0.0).count();
    assert_eq!(
        valid as u64,
        frames[0]["points"].as_u64().unwrap(),
        "one point per valid pixel"
    );
    assert!(depth.iter().all(|&d| d <= 5.0));
    let ply = std::fs::read(out.join("frame_000_points.ply")).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian"));
    assert!(out.join("frame_002_depth.png").exists());
}

#[test]
fn cpu_and_gpu_render_the_same_pngs() {
    let dir = common::tempdir();
    let mut outs = Vec::new();
    for device in ["gpu", "cpu"] {
        let out = dir.path().join(device);
        let o = scage(&[
            "render",
            "--scene",
            "proc:tiny",
            "--width",
            "40",
            "--height",
            "40",
            "--device",
            device,
            "--pose",
            "1.5,1.5,1.2,30,-5",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        outs.push(
            scage::export::depth_png::read_depth_mm_png(&out.join("frame_000_depth_mm.png"))
                .unwrap()
                .2,
        );
    }
    let differ = outs[0]
        .iter()
        .zip(&outs[1])
        .filter(|(a, b)| (*a - *b).abs() > 0.0011)
        .count();
    assert!(differ <= 4, "{differ} pixels differ between GPU and CPU");
}

#[test]
fn scene_generate_export_and_info_round_trip() {
    let dir = common::tempdir();
    let glb = dir.path().join("apt.glb");
    let o = scage(&[
        "scene",
        "generate",
        "--seed",
        "1000123",
        "--rooms",
        "3",
        "--size",
        "8x6",
        "--out",
        glb.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let generated: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let o = scage(&["scene", "info", "--scene", glb.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["triangles"], generated["triangles"]);
    let ply = dir.path().join("default.ply");
    assert!(
        scage(&[
            "scene",
            "export",
            "--scene",
            "proc:default",
            "--out",
            ply.to_str().unwrap()
        ])
        .status
        .success()
    );
    assert!(
        scage(&["scene", "list"])
            .stdout
            .starts_with(b"proc:default")
    );
}

#[test]
fn bad_input_is_a_one_line_error() {
    for args in [
        vec!["render", "--scene", "/no/such/scene.glb"],
        vec!["render", "--scene", "proc:tiny", "--pose", "1,2"],
        vec!["render", "--scene", "proc:tiny", "--max-depth=-3"],
        vec!["render", "--scene", "proc:nope"],
        vec!["scene", "export", "--scene", "proc:tiny", "--out", "x.stl"],
        vec![
            "explore",
            "--scene",
            "proc:tiny",
            "--explore-box",
            "0,0,0,1,1",
        ],
        vec![
            "explore",
            "--scene",
            "proc:tiny",
            "--explore-box",
            "0,0,0,-1,1,1",
        ],
        vec!["explore", "--scene", "proc:tiny", "--start-pose", "1,2"],
        vec![
            "explore",
            "--scene",
            "proc:tiny",
            "--start-pose",
            "-50,0,1.2,0",
        ],
        vec![
            "explore",
            "--scene",
            "proc:tiny",
            "--policy",
            "frontier",
            "--align-depth",
            "--align-strength",
            "2",
        ],
        vec!["scene", "starts", "--scene", "proc:tiny", "-n", "0"],
        vec!["explore", "--scene", "proc:tiny", "--steps", "0"],
        vec!["bench", "--suite", "proc-dev", "--steps", "0"],
        vec![
            "--adapter",
            "no-such-gpu-xyz",
            "render",
            "--scene",
            "proc:tiny",
        ],
    ] {
        let o = scage(&args);
        assert!(!o.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        let ours: Vec<&str> = err
            .lines()
            .filter(|l| l.starts_with("scage: error:"))
            .collect();
        assert_eq!(ours.len(), 1, "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn no_adapter_says_what_to_install() {
    // No DX12 adapters exist on Linux; on Windows this backend is real, so skip there.
    if cfg!(windows) {
        return;
    }
    let o = scage(&["--backend", "dx12", "render", "--scene", "proc:tiny"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no GPU adapter") && err.contains("mesa-vulkan-drivers"),
        "{err}"
    );
}

#[test]
fn a_bench_with_a_failed_episode_reports_it_and_exits_non_zero() {
    let dir = common::tempdir();
    let suite = dir.path().join("suite.json");
    std::fs::write(
        &suite,
        r#"{"name": "t", "scenes": [{"scene": "gone.obj"}]}"#,
    )
    .unwrap();
    let out = dir.path().join("b");
    let o = scage(&[
        "bench",
        "--suite",
        suite.to_str().unwrap(),
        "--policies",
        "frontier",
        "--starts",
        "1",
        "--runs",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    assert!(
        stderr.contains("1 episode(s) failed") && stderr.contains("gone.obj"),
        "{stderr}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("gone.obj"), "{report}");
    assert!(
        out.join("episodes/gone_obj__frontier__s0__r0.failed.json")
            .exists()
    );
}

#[test]
fn bench_compare_of_a_folder_without_episodes_is_one_line_naming_it() {
    let dir = common::tempdir();
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(empty.join("episodes")).unwrap();
    let e = empty.to_str().unwrap();
    let o = scage(&["bench", "compare", e, e]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains(e) && stderr.contains("no finished episode"),
        "{stderr}"
    );
    let o = scage(&["bench", "compare", e, e, "--pair", "scage"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("--pair") && stderr.contains("A_LABEL=B_LABEL"),
        "{stderr}"
    );
}

#[test]
fn scene_starts_on_a_mesh_writes_a_suite_and_explore_takes_a_start_pose() {
    let dir = common::tempdir();
    let ply = dir.path().join("tiny.ply");
    let p = ply.to_str().unwrap();
    assert!(
        scage(&["scene", "export", "--scene", "proc:tiny", "--out", p])
            .status
            .success()
    );
    let suite = dir.path().join("suite.json");
    let o = scage(&[
        "scene",
        "starts",
        "--scene",
        p,
        "-n",
        "2",
        "--seed",
        "3",
        "--out",
        suite.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let starts: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let starts = starts.as_array().unwrap();
    assert_eq!(starts.len(), 2);
    let loaded = scage::bench::Suite::load(suite.to_str().unwrap()).unwrap();
    let scene = loaded.scene(&loaded.scenes[0]).unwrap();
    assert_eq!(scene.start_poses.len(), 2);
    for (pose, printed) in scene.start_poses.iter().zip(starts) {
        let xyz = printed["position_m"].as_array().unwrap();
        assert!((pose.position.x as f64 - xyz[0].as_f64().unwrap()).abs() < 1e-5);
    }
    // One of them, given directly.
    let arg = starts[1]["start_pose_arg"].as_str().unwrap();
    let out = dir.path().join("ep");
    let o = scage(&[
        "explore",
        "--scene",
        p,
        "--policy",
        "frontier",
        "--start-pose",
        arg,
        "--steps",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("steps.csv")).unwrap();
    let first: Vec<f32> = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .skip(3)
        .take(3)
        .map(|v| v.parse().unwrap())
        .collect();
    let want = &scene.start_poses[1].position;
    assert!(
        (first[0] - want.x).abs() < 2e-3 && (first[1] - want.y).abs() < 2e-3,
        "{first:?} vs {want}"
    );
    assert!(out.join("coverage.png").exists());
    // One GIF frame per step over 3 steps, each the size of the top-down view.
    use image::AnimationDecoder;
    let gif = std::io::BufReader::new(std::fs::File::open(out.join("episode.gif")).unwrap());
    let frames = image::codecs::gif::GifDecoder::new(gif)
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    assert_eq!(frames.len(), 3);
    assert!(frames[0].buffer().width() > 100);
    assert!(!out.join("episode.gif.tmp").exists());
}
