#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A VMRD annotation (Annotations/NNNNN.xml: objects, boxes, fathers/children).
fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = mtgrasp_data::vmrd::parse_annotation(text, Path::new("fuzz"));
});
