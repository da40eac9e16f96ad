#![no_main]
//! Fuzz target: see fuzz/README.md. Any input must give `Ok` or an error, never a panic,
//! a hang or unbounded memory.

use libfuzzer_sys::fuzz_target;
use std::path::Path;

// A VMRD grasp file (Grasps/NNNNN.txt), alone and checked against an annotation's objects.
fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz");
    let _ = mtgrasp_data::vmrd::parse_grasps(text, path, None);
    // An input may also hold an annotation, a line `---`, then grasps checked against it.
    if let Some((xml, grasps)) = text.split_once("\n---\n")
        && let Ok(ann) = mtgrasp_data::vmrd::parse_annotation(xml, path)
    {
        let _ = mtgrasp_data::vmrd::parse_grasps(grasps, path, Some(&ann.objects));
    }
});
