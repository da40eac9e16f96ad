//! End-to-end tests of `mtgrasp data check` on the workspace's fixtures and the real
//! Cornell sample (`$MTGRASP_DATA/cornell`).

mod util;
use util::mtgrasp;

use predicates::prelude::*;

use mtgrasp_testutil::vmrd_fixture_copy as vmrd_copy;

#[test]
fn valid_vmrd_set_passes_with_a_summary() {
    let dir = vmrd_copy("vmrd", &[]);
    mtgrasp()
        .args(["data", "check"])
        .arg(dir.path())
        .assert()
        .success()
        .stdout(predicate::str::contains("format"))
        .stdout(predicate::str::contains("vmrd"))
        .stdout(predicate::str::contains("rectangles kept / dropped (NaN)"))
        .stdout(predicate::str::is_match(r"samples\s+3\n").unwrap())
        .stdout(predicate::str::is_match(r"relations: parent / child links\s+2 / 2").unwrap())
        .stdout(predicate::str::contains("grasp with NaN corners dropped"))
        .stdout(predicate::str::contains("ok: 0 errors"));
}

#[test]
fn broken_vmrd_set_fails_and_lists_errors() {
    let dir = vmrd_copy("vmrd-broken", &["00016"]);
    mtgrasp()
        .args(["data", "check", "--format", "vmrd"])
        .arg(dir.path())
        .assert()
        .failure()
        .code(1)
        .stdout(predicate::str::contains("errors (8, first 8 listed)"))
        .stdout(predicate::str::contains(
            "00011.xml:5: unknown class \"spoon\"",
        ))
        .stdout(predicate::str::contains(
            "00014.txt:2: grasp for object index 7",
        ))
        .stdout(predicate::str::contains("00016.jpg: missing image"))
        .stderr(predicate::str::contains("error:"))
        .stderr(predicate::str::contains("broken data set: 8 errors"));
    // --max-problems limits the list
    mtgrasp()
        .args(["data", "check", "--max-problems", "2"])
        .arg(dir.path())
        .assert()
        .failure()
        .stdout(predicate::str::contains("errors (8, first 2 listed)"))
        .stdout(predicate::str::contains("missing image").not());
    // --max-problems 0 lists none and does not point at a list above.
    mtgrasp()
        .args(["data", "check", "--max-problems", "0"])
        .arg(dir.path())
        .assert()
        .failure()
        .stdout(predicate::str::contains("errors: 8 (none listed"))
        .stderr(predicate::str::contains("listed above").not())
        .stderr(predicate::str::contains("rerun without --max-problems 0"));
}

#[test]
fn json_output_is_one_object() {
    let dir = vmrd_copy("vmrd-broken", &["00016"]);
    let out = mtgrasp()
        .args(["data", "check", "--json", "--quick"])
        .arg(dir.path())
        .assert()
        .failure()
        .get_output()
        .stdout
        .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["broken"], true);
    assert_eq!(v["errors"].as_array().unwrap().len(), 8);
    assert_eq!(v["summary"]["samples"], 1);
}

#[test]
fn unknown_folder_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    mtgrasp()
        .args(["data", "check"])
        .arg(dir.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("use --format"));
    mtgrasp()
        .args(["data", "check"])
        .arg(dir.path().join("missing"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("not a folder"));
    mtgrasp()
        .args(["data", "check", "--format", "coco"])
        .arg(dir.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("invalid value 'coco'"));
}

#[test]
fn real_cornell_sample_reports_81_samples() {
    let Some(root) = mtgrasp_testutil::real_data("cornell") else {
        return;
    };
    mtgrasp()
        .args(["data", "check"])
        .arg(&root)
        .assert()
        .success()
        .stdout(predicate::str::is_match(r"samples\s+81\n").unwrap())
        .stdout(predicate::str::contains("format"))
        .stdout(predicate::str::contains("cornell"))
        .stdout(predicate::str::contains(
            "pcd0165cpos.txt:9: rectangle with NaN corners dropped",
        ))
        .stdout(predicate::str::contains("physical objects (ids)"))
        .stdout(predicate::str::contains("ok: 0 errors"));
}
