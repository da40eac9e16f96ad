#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A predictions file (predictions.jsonl), as plan, draw and eval read it.
fuzz_target!(|data: &[u8]| {
    let _ = mtgrasp_scene::predictions::parse_predictions(data, Path::new("fuzz"));
});
