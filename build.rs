//! Stamps the build with the commit it came from (`SCAGE_CODE_VERSION`,
//! `git describe --always --dirty`, or `unknown` outside a git checkout), so
//! that an episode records which code produced it and a resumed bench can
//! refuse to mix episodes of different code.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
}

fn main() {
    let version = git(&["describe", "--always", "--dirty", "--abbrev=12"])
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=SCAGE_CODE_VERSION={version}");
    // Rerun on a commit or checkout (the git dir's HEAD, refs and index) and
    // on any edit of the sources (for the dirty flag).
    if let Some(git_dir) = git(&["rev-parse", "--git-dir"]) {
        for p in ["HEAD", "index", "packed-refs", "refs/heads"] {
            println!("cargo:rerun-if-changed={git_dir}/{p}");
        }
    }
    for p in [
        "src",
        "shaders",
        "assets",
        "Cargo.toml",
        "Cargo.lock",
        "build.rs",
    ] {
        println!("cargo:rerun-if-changed={p}");
    }
}
