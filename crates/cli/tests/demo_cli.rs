//! End-to-end test of `mtgrasp demo` at a tiny size: every step of the chain runs for real
//! (synth, train, predict, eval) and leaves its outputs.

mod util;
use util::mtgrasp;

use predicates::prelude::*;

#[test]
fn tiny_demo_runs_the_whole_chain() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = || {
        mtgrasp()
            .args(["demo", "--scenes", "30", "--epochs", "1", "--out"])
            .arg(&out)
            .assert()
            .success()
    };
    run()
        .stdout(predicate::str::contains("$ mtgrasp synth vmrd"))
        .stdout(predicate::str::contains("--classes box,banana,apple"))
        .stdout(predicate::str::contains("$ mtgrasp train --config"))
        .stdout(predicate::str::contains("$ mtgrasp predict"))
        .stdout(predicate::str::contains("$ mtgrasp eval vmrd"))
        .stdout(predicate::str::contains("mAPg"));
    for f in [
        "demo-train.toml",
        "data/synth.json",
        "run/metrics.csv",
        "run/curves.png",
        "predict/predictions.jsonl",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let test = std::fs::read_to_string(out.join("data/ImageSets/Main/test.txt")).unwrap();
    let first = test.lines().next().expect("a test image");
    assert!(out.join("predict").join(format!("{first}.png")).is_file());
    // Only the chosen classes occur in the simulated piles.
    let ds = mtgrasp_data::Dataset::load(out.join("data")).unwrap();
    let allowed: Vec<&str> = "box,banana,apple,cup,screwdriver,tape,bottle,umbrella"
        .split(',')
        .collect();
    assert!(ds.samples.iter().all(|s| {
        s.objects
            .iter()
            .all(|o| allowed.contains(&ds.classes[o.class].as_str()))
    }));
    // Running it again resumes every step: the finished training is not redone.
    run().stdout(predicate::str::contains("--resume"));
}

/// Every argument is checked before the first scene is simulated: each mistake fails at
/// once, with nothing written.
#[test]
fn demo_checks_every_argument_before_the_first_scene() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let fails = |extra: &[&str], message: &str| {
        mtgrasp()
            .arg("demo")
            .args(extra)
            .arg("--out")
            .arg(&out)
            .assert()
            .failure()
            .stderr(predicate::str::contains(message.to_string()));
        assert!(!out.exists(), "{extra:?} wrote {}", out.display());
    };
    fails(
        &["--target", "spaceship"],
        "unknown target class \"spaceship\"",
    );
    fails(
        &["--classes", "box,apple", "--target", "cup"],
        "known classes: box, apple",
    );
    fails(&["--classes", "box,spoon"], "--classes");
    fails(&["--scenes", "1"], "--scenes must be 2");
    fails(&["--epochs", "0"], "train.epochs");
    fails(&["--device", "tpu"], "--device");
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    mtgrasp()
        .args(["demo", "--out"])
        .arg(&file)
        .assert()
        .failure()
        .stderr(predicate::str::contains("--out must be a folder"));
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}
