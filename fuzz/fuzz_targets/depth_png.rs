#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A 16-bit grey depth PNG in millimetres (VMRD-format Depth/NNNNN.png).
fuzz_target!(|data: &[u8]| {
    if let Ok(d) = mtgrasp_data::image_io::decode_depth_png_mm(data, Path::new("fuzz")) {
        assert_eq!(d.data.len(), d.width as usize * d.height as usize);
    }
});
