#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;

// A JSON body of `POST /v1/detect` (fields, base64 images, intrinsics, transform),
// checked and decoded as the server does before the network runs.
fuzz_target!(|data: &[u8]| {
    let limits = mtgrasp_serve::Limits {
        max_image_side: 1024,
        max_pixels: 1 << 20,
        ..Default::default()
    };
    let _ = mtgrasp_serve::check_json_request(data, &limits);
});
