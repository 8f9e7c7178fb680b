//! The module structure the crate docs promise: `src/lib.rs` declares the
//! top-level modules in dependency order, and every file may use only the
//! modules declared before its own (plus itself). So there is no module
//! cycle, and a policy (declared before `scene` and `sim`) cannot name the
//! scene, the renderer or the ground truth.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Top-level modules in the order `lib.rs` declares them.
fn declared_order() -> Vec<String> {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    lib.lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';').to_string())
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level modules a source text names as `crate::NAME` (code only, not comments).
fn crate_references(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let tail = &rest[i + "crate::".len()..];
            let name: String = tail
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            let preceded_by_ident = rest[..i]
                .chars()
                .last()
                .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_');
            if !name.is_empty() && !preceded_by_ident {
                out.insert(name);
            }
            rest = tail;
        }
    }
    out
}

/// (file, its module, the module it must not use) for every violation.
fn violations() -> Vec<(String, String, String)> {
    let order = declared_order();
    let rank = |m: &str| order.iter().position(|o| o == m);
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut bad = Vec::new();
    for f in files {
        let rel = f.strip_prefix(src()).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let module = first.trim_end_matches(".rs").to_string();
        if module == "lib" || module == "main" {
            continue;
        }
        let own =
            rank(&module).unwrap_or_else(|| panic!("{} is not declared in lib.rs", rel.display()));
        let text = std::fs::read_to_string(&f).unwrap();
        for used in crate_references(&text) {
            // Re-exported items of lib.rs (`crate::Error`, `crate::Result`).
            if used.chars().next().is_some_and(|c| c.is_ascii_uppercase()) {
                continue;
            }
            match rank(&used) {
                Some(r) if r <= own => {}
                _ => bad.push((rel.display().to_string(), module.clone(), used)),
            }
        }
    }
    bad
}

#[test]
fn every_module_uses_only_modules_declared_before_it() {
    let bad = violations();
    assert!(
        bad.is_empty(),
        "dependencies against the data flow (file, module, uses):\n{}",
        bad.iter()
            .map(|(f, m, u)| format!("  {f}: {m} uses {u}"))
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn policies_come_before_the_simulator() {
    let order = declared_order();
    let at = |m: &str| order.iter().position(|o| o == m).unwrap();
    for hidden in ["scene", "sim", "episode", "bench", "jobs", "cli"] {
        assert!(
            at("policy") < at(hidden),
            "policy must be declared before {hidden}"
        );
    }
    for robot_side in ["sensor", "map", "anomaly", "plan"] {
        assert!(
            at(robot_side) < at("scene"),
            "{robot_side} must not see the scene"
        );
    }
}

#[test]
fn the_reference_scanner_finds_what_it_should() {
    let refs = crate_references(
        "use crate::sim::Judge; // crate::jobs in a comment\nlet x = my_crate::scene; f(crate::map::X)",
    );
    assert_eq!(refs, ["map", "sim"].iter().map(|s| s.to_string()).collect());
}
