//! End-to-end tests of `mtgrasp synth`: the output passes `mtgrasp data check`, is
//! byte-identical across runs and thread counts, and `--resume` fills in what is missing.

mod util;
use util::mtgrasp;

use predicates::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

fn synth(format: &str, out: &Path, extra: &[&str]) {
    mtgrasp()
        .arg("synth")
        .arg(format)
        .args(["--size", "160x120", "--seed", "3", "--quiet", "--out"])
        .arg(out)
        .args(extra)
        .assert()
        .success()
        .stdout(predicate::str::contains("scenes written"));
}

/// Every file under `root` (relative path -> bytes).
fn files(root: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn vmrd_output_is_deterministic_across_thread_counts_and_passes_data_check() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    synth("vmrd", a.path(), &["--scenes", "8", "--threads", "1"]);
    synth("vmrd", b.path(), &["--scenes", "8", "--threads", "2"]);
    let (fa, fb) = (files(a.path()), files(b.path()));
    assert!(fa.contains_key("ImageSets/Main/trainval.txt"));
    assert!(fa.contains_key("JPEGImages/00001.jpg"));
    assert!(fa.contains_key("Depth/00008.png"));
    assert!(fa.contains_key("World/00008.json"));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (k, v) in &fa {
        assert!(fb[k] == *v, "{k} differs between 1 and 2 threads");
    }
    mtgrasp()
        .args(["data", "check"])
        .arg(a.path())
        .assert()
        .success()
        .stdout(predicate::str::contains("ok: 0 errors"));
}

#[test]
fn resume_rebuilds_exactly_what_is_missing() {
    let a = tempfile::tempdir().unwrap();
    synth("vmrd", a.path(), &["--scenes", "5", "--kind", "stacking"]);
    let before = files(a.path());
    // Lose one scene (as if the run had been killed before it finished) and resume.
    for rel in [
        "World/00003.json",
        "JPEGImages/00003.jpg",
        "Annotations/00003.xml",
    ] {
        std::fs::remove_file(a.path().join(rel)).unwrap();
    }
    mtgrasp()
        .arg("synth")
        .arg("vmrd")
        .args(["--size", "160x120", "--seed", "3", "--quiet", "--resume"])
        .args(["--scenes", "5", "--kind", "stacking", "--out"])
        .arg(a.path())
        .assert()
        .success()
        .stdout(
            predicate::str::contains("1 scenes written")
                .and(predicate::str::contains("4 already there")),
        );
    let after = files(a.path());
    for (k, v) in &before {
        if k != "synth.json" {
            assert!(after[k] == *v, "{k} differs after resume");
        }
    }
}

#[test]
fn cornell_output_passes_data_check() {
    let a = tempfile::tempdir().unwrap();
    synth("cornell", a.path(), &["--scenes", "5"]);
    let f = files(a.path());
    for name in [
        "pcd0001r.png",
        "pcd0001d.tiff",
        "pcd0001cpos.txt",
        "pcd0001cneg.txt",
        "objects.tsv",
    ] {
        assert!(f.contains_key(name), "{name} missing");
    }
    let tsv = String::from_utf8(f["objects.tsv"].clone()).unwrap();
    assert_eq!(tsv.lines().count(), 6, "header + one row per image:\n{tsv}");
    mtgrasp()
        .args(["data", "check"])
        .arg(a.path())
        .assert()
        .success()
        .stdout(predicate::str::contains("ok: 0 errors"));
}

#[test]
fn bad_arguments_are_clear_errors() {
    let a = tempfile::tempdir().unwrap();
    mtgrasp()
        .args([
            "synth", "cornell", "--scenes", "2", "--kind", "stacking", "--out",
        ])
        .arg(a.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("single-object piles"));
    mtgrasp()
        .args(["synth", "vmrd", "--scenes", "2", "--size", "640", "--out"])
        .arg(a.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("WxH"));
    mtgrasp()
        .args([
            "synth",
            "vmrd",
            "--scenes",
            "2",
            "--objects",
            "5-2",
            "--out",
        ])
        .arg(a.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("MIN <= MAX"));
    mtgrasp()
        .args(["synth", "vmrd", "--scenes", "2", "--kind", "heap", "--out"])
        .arg(a.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("unknown pile kind"));
}

/// A new run refuses a folder that already holds files (a data set is never overwritten
/// by accident); `--force` writes anyway; `--resume` with fewer scenes is refused.
#[test]
fn existing_data_sets_are_never_overwritten_by_accident() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let synth = |extra: &[&str]| {
        mtgrasp()
            .args(["synth", "vmrd", "--size", "64x48", "--seed", "3", "--quiet"])
            .args(["--objects", "2-2", "--kind", "cluttered", "--out"])
            .arg(&out)
            .args(extra)
            .assert()
    };
    synth(&["--scenes", "3"]).success();
    let before = files(&out);
    synth(&["--scenes", "3"])
        .failure()
        .stderr(predicate::str::contains("is not empty"))
        .stderr(predicate::str::contains("synth.json"));
    assert_eq!(files(&out), before);
    synth(&["--scenes", "2", "--resume"])
        .failure()
        .stderr(predicate::str::contains("orphaned"));
    synth(&["--scenes", "3", "--force"]).success();
    assert_eq!(files(&out), before);
    synth(&["--scenes", "3", "--force", "--threads", "100000"])
        .failure()
        .stderr(predicate::str::contains("threads"));
}
