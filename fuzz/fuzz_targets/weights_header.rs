#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A weights file's safetensors header, metadata and model configuration: everything
// read before the network is built.
fuzz_target!(|data: &[u8]| {
    let _ = mtgrasp_model::parse_weights_info(data, Path::new("fuzz.safetensors"));
});
