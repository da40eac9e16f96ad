#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A Cornell grasp rectangle file (pcdNNNNcpos.txt / cneg.txt).
fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(f) = mtgrasp_data::cornell::parse_rects(text, Path::new("fuzz")) {
        // Every kept corner is a number (NaN rectangles are dropped, infinities refused).
        assert!(
            f.rects
                .iter()
                .flatten()
                .all(|p| p.x.is_finite() && p.y.is_finite())
        );
    }
});
