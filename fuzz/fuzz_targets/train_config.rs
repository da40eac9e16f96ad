#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A training configuration (TOML; model sizes checked against mtgrasp_model::config::limits).
fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = mtgrasp_train::config::TrainConfig::from_toml(text, Path::new("fuzz.toml"));
});
