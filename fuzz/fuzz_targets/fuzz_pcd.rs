//! PCD point clouds (ascii, binary, binary_compressed): any bytes give a
//! cloud or an error, never a panic, an abort or an allocation the input
//! does not back (`scage::logs::points::read_pcd_bytes`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = scage::logs::points::read_pcd_bytes(data, std::path::Path::new("fuzz.pcd"));
});
