//! Any bytes given to the obj loader yield a mesh or an error, never a panic or hang.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scage::scene::load::{LoadOptions, MeshFormat, load_mesh_bytes};

fuzz_target!(|data: &[u8]| {
    let _ = load_mesh_bytes(data, MeshFormat::Obj, std::path::Path::new("fuzz"), None, &LoadOptions::default());
});
