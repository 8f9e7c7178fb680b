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

#[test]
fn every_kernel_layout_matches_naga_reflection() {
    use scage::gpu::shaders::ALL_LAYOUTS;
    for layout in ALL_LAYOUTS {
        if let Err(e) = layout.check() {
            panic!("{e}");
        }
    }
    // Every entry point of every kernel file has a layout.
    for k in ALL_KERNELS {
        let module = k.validate().unwrap();
        for ep in &module.entry_points {
            assert!(
                ALL_LAYOUTS
                    .iter()
                    .any(|l| l.source.file == k.file && l.entry_point == ep.name),
                "shaders/{} entry point {} has no KernelLayout in src/gpu/shaders.rs",
                k.file,
                ep.name
            );
        }
    }
}

#[test]
fn a_wrong_layout_is_an_error_naming_the_binding() {
    use scage::gpu::kernel::{Access, KernelLayout};
    use scage::gpu::shaders::{GATHER, MAP_GATHER};
    // gather's binding 4 is read_write storage; declare it read-only.
    let mut bindings = GATHER.bindings.to_vec();
    bindings[4] = Access::Read;
    let wrong = KernelLayout {
        source: &MAP_GATHER,
        entry_point: "gather",
        bindings: Box::leak(bindings.into_boxed_slice()),
    };
    let e = wrong.check().unwrap_err().to_string();
    assert!(
        e.contains("map_gather.wgsl") && e.contains("binding 4"),
        "{e}"
    );
    // Too few bindings for what the entry point uses.
    let short = KernelLayout {
        source: &MAP_GATHER,
        entry_point: "gather",
        bindings: &GATHER.bindings[..2],
    };
    let e = short.check().unwrap_err().to_string();
    assert!(e.contains("declares only 2"), "{e}");
    let missing = KernelLayout {
        source: &MAP_GATHER,
        entry_point: "no_such_entry",
        bindings: GATHER.bindings,
    };
    assert!(missing.check().is_err());
}

#[test]
fn mirrored_structs_have_the_rust_size_in_every_kernel() {
    use scage::gpu::types::WGSL_MIRRORS;
    let mut seen = BTreeSet::new();
    for k in ALL_KERNELS {
        let module = k.validate().unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        for (handle, ty) in module.types.iter() {
            let Some(name) = ty.name.as_deref() else {
                continue;
            };
            if let Some((_, rust)) = WGSL_MIRRORS.iter().find(|(n, _)| *n == name) {
                assert_eq!(
                    layouter[handle].size as usize, *rust,
                    "struct {name} in shaders/{}: WGSL size vs Rust Gpu{name}",
                    k.file
                );
                seen.insert(name.to_string());
            }
        }
    }
    let all: BTreeSet<String> = WGSL_MIRRORS.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(
        seen, all,
        "every mirrored struct is declared by some kernel"
    );
}

#[test]
fn a_kernel_cannot_redeclare_a_shared_constant() {
    // Shared constants come from the generated prelude; WGSL rejects a second
    // declaration, so a constant cannot be written twice.
    let twice = scage::gpu::kernel::KernelSource {
        file: "twice.wgsl",
        source: "const POINT_WORDS: u32 = 8u;\n@compute @workgroup_size(1) fn main() {}",
        shared: &[],
    };
    assert!(twice.validate().is_err());
    let uses = scage::gpu::kernel::KernelSource {
        file: "uses.wgsl",
        source: "@compute @workgroup_size(1) fn main() { let w = POINT_WORDS * VOXELS_PER_BLOCK; }",
        shared: &[],
    };
    uses.validate().unwrap();
}
