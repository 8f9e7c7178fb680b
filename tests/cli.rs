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
