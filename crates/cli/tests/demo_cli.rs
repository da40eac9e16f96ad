//! End-to-end tests of `mtgrasp demo` at a tiny size: every step of the chain runs for real
//! (synth, train with --train, predict, eval) and leaves its outputs; the default path uses
//! the repository's built-in model (models/vmrd-sim).

mod util;
use util::mtgrasp;

use predicates::prelude::*;

#[test]
fn tiny_demo_with_training_runs_the_whole_chain() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = || {
        mtgrasp()
            .args([
                "demo", "--train", "--scenes", "30", "--epochs", "1", "--out",
            ])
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

/// The default demo: unseen piles, the built-in model, its numbers; no training.
#[test]
fn default_demo_runs_the_built_in_model_on_unseen_piles() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    mtgrasp()
        .args(["demo", "--scenes", "6", "--out"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "models/vmrd-sim/model.safetensors",
        ))
        .stdout(predicate::str::contains("--seed 1001"))
        .stdout(predicate::str::contains("--test-fraction 1"))
        .stdout(predicate::str::contains("--classes box,banana,apple"))
        .stdout(predicate::str::contains("$ mtgrasp train").not())
        .stdout(predicate::str::contains("mAPg"));
    let test = std::fs::read_to_string(out.join("data/ImageSets/Main/test.txt")).unwrap();
    assert_eq!(test.lines().count(), 6, "every pile is a test pile");
    let records = mtgrasp_scene::read_predictions(&out.join("predict/predictions.jsonl")).unwrap();
    assert_eq!(records.len(), 6);
    assert!(!out.join("run").exists());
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
        &["--train", "--classes", "box,apple", "--target", "cup"],
        "known classes: box, apple",
    );
    fails(&["--train", "--classes", "box,spoon"], "--classes");
    fails(&["--classes", "box,spoon"], "--classes");
    fails(
        &["--classes", "box,apple", "--target", "cup"],
        "known classes: box, apple",
    );
    fails(&["--train", "--scenes", "1"], "--scenes must be 2");
    fails(&["--scenes", "0"], "--scenes must be 1");
    fails(&["--train", "--epochs", "0"], "train.epochs");
    fails(&["--device", "tpu"], "--device");
    fails(&["--seed", "7"], "made the built-in model's training piles");
    fails(&["--weights", "no-such-run"], "no-such-run");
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
