#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// The image-to-object tables of Cornell: objects.tsv and the original z.txt.
fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = mtgrasp_data::cornell::parse_objects_tsv(text, Path::new("fuzz"));
    let _ = mtgrasp_data::cornell::parse_z_txt(text, Path::new("fuzz"));
});
