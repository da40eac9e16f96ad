#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A depth TIFF (float metres or 16-bit millimetres), as Cornell's pcdNNNNd.tiff.
fuzz_target!(|data: &[u8]| {
    if let Ok(d) = mtgrasp_data::image_io::decode_depth_tiff(data, Path::new("fuzz")) {
        assert_eq!(d.data.len(), d.width as usize * d.height as usize);
    }
});
