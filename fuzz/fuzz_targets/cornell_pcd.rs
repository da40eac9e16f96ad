#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A Cornell point cloud (pcdNNNN.txt), read as a 640x480 depth image.
fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(d) = mtgrasp_data::cornell::parse_pcd_depth(text, Path::new("fuzz"), 640, 480) {
        assert_eq!(d.data.len(), 640 * 480);
    }
});
