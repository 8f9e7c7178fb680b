//! ROS 2 MCAP bags: any bytes give a log whose every frame decodes or
//! fails with an error, never a panic or an abort. The target calls the
//! parser directly, without the `catch_unwind` that `BagLog::open` puts
//! around it, so a panic inside the MCAP or CDR crates shows up here.
#![no_main]

use libfuzzer_sys::fuzz_target;
use scage::logs::{FrameSource, LogOptions};

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.mcap");
    if let Ok(log) = scage::logs::bag::BagLog::parse(data, path, &LogOptions::default()) {
        for i in 0..log.len() {
            let _ = log.frame(i);
        }
    }
});
