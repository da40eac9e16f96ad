//! The CLI tests' shared harness (each `tests/*.rs` file includes it with `mod util;`):
//! the `mtgrasp` command under test, and re-exports of the workspace harness
//! (`mtgrasp_testutil`: fixtures, the real sample data, temporary copies).
// Each test file uses a different part of it.
#![allow(dead_code, unused_imports)]

pub use mtgrasp_testutil::{copy_dir, fixture, fixture_copy, real_data, vmrd_fixture_copy};

/// The `mtgrasp` binary built for these tests, as a command to add arguments to.
pub fn mtgrasp() -> assert_cmd::Command {
    assert_cmd::Command::cargo_bin("mtgrasp").unwrap()
}
