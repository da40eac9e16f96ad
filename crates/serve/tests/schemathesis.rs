//! schemathesis (property-based API testing, from PyPI) against the running server with
//! its own `/openapi.json`: every operation, every check (server errors, status codes,
//! content types, response schemas, schema-valid requests accepted and invalid ones
//! refused), except `positive_data_acceptance`: a request can be schema-valid and still
//! wrong in what no JSON schema can say (image bytes that do not decode, a 4x4 matrix
//! that is not a rigid transform), and such a request must get its 400. `.ci/run` installs it (`pip install schemathesis` in a virtual environment)
//! and points `MTGRASP_SCHEMATHESIS` at its `st`; a short pass, fixed seed.

mod common;
use common::*;

use mtgrasp_serve::Limits;
use std::process::Command;

#[test]
fn schemathesis_finds_no_failure() {
    let Some(st) = mtgrasp_testutil::external_tool(
        "MTGRASP_SCHEMATHESIS",
        &["st", "schemathesis"],
        "pip install schemathesis",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (server, _c) = serve_tiny(dir.path(), Limits::default());
    let examples = std::env::var("MTGRASP_SCHEMATHESIS_EXAMPLES").unwrap_or_else(|_| "40".into());
    let out = Command::new(&st)
        .current_dir(dir.path())
        .args(["run", &format!("{}/openapi.json", server.url())])
        .args([
            "--checks",
            "all",
            "--exclude-checks",
            "positive_data_acceptance",
        ])
        .args(["--workers", "1", "--seed", "1"])
        .args(["--max-examples", &examples])
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "schemathesis failed:\n{text}");
    // Every operation it selected (all of the document's) was tested.
    let total = text
        .split("Selected: ")
        .nth(1)
        .and_then(|t| t.split_once('/'))
        .and_then(|(_, t)| t.split_whitespace().next())
        .expect("a summary line `Selected: n/m`");
    assert!(
        text.contains(&format!("Tested: {total}")),
        "not every operation was tested:\n{text}"
    );
}
