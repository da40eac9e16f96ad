#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A colour image (PNG, JPEG or TIFF), as every command reads them.
fuzz_target!(|data: &[u8]| {
    let _ = mtgrasp_data::image_io::decode_rgb(data, Path::new("fuzz"));
});
