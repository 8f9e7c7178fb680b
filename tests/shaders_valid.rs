//! Every WGSL kernel parses and validates with naga (with its shared prelude),
//! and every `.wgsl` file under `shaders/` is registered, so none escapes validation.

use std::collections::BTreeSet;
use std::path::Path;

use scage::gpu::shaders::{ALL_KERNELS, ALL_SHARED};

#[test]
fn every_kernel_validates_with_naga() {
    for k in ALL_KERNELS {
        if let Err(e) = k.validate() {
            panic!("{e}");
        }
    }
}

#[test]
fn every_wgsl_file_is_registered() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut on_disk = BTreeSet::new();
    for entry in std::fs::read_dir(&root).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".wgsl") {
            on_disk.insert(name);
        }
    }
    for entry in std::fs::read_dir(root.join("shared")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name.ends_with(".wgsl") {
            on_disk.insert(format!("shared/{name}"));
        }
    }
    let registered: BTreeSet<String> = ALL_KERNELS
        .iter()
        .map(|k| k.file.to_string())
        .chain(ALL_SHARED.iter().map(|s| format!("shared/{}", s.file)))
        .collect();
    assert_eq!(
        on_disk, registered,
        "shaders/ and src/gpu/shaders.rs disagree"
    );
}

#[test]
fn a_broken_shader_is_reported_with_its_file_name() {
    let broken = scage::gpu::kernel::KernelSource {
        file: "broken.wgsl",
        source: "@compute @workgroup_size(1) fn main() { let x: u32 = 1.5; }",
        shared: &[],
    };
    let err = broken.validate().unwrap_err().to_string();
    assert!(err.contains("broken.wgsl"), "{err}");
}
