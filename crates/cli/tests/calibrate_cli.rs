//! `mtgrasp calibrate`: thresholds chosen on simulated piles, written beside the weights,
//! and what the commands that load those weights do with them.

mod util;
use util::mtgrasp;

use mtgrasp_infer::Calibration;
use mtgrasp_model::testing::seeded_net_with_gain;
use mtgrasp_model::{Device, ModelConfig};
use predicates::prelude::*;
use std::path::{Path, PathBuf};

/// A random tiny VMRD network in `dir/name/model.safetensors` (its own folder, where a
/// calibration file goes).
fn weights(dir: &Path, name: &str) -> PathBuf {
    let folder = dir.join(name);
    std::fs::create_dir_all(&folder).unwrap();
    let file = folder.join("model.safetensors");
    let cfg = ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES);
    seeded_net_with_gain(&cfg, &Device::flex(), 5, 6f32.sqrt())
        .unwrap()
        .save(&file)
        .unwrap();
    file
}

/// Six small labelled piles, all in the `test` image set.
fn piles(dir: &Path) -> PathBuf {
    let data = dir.join("val");
    mtgrasp()
        .args([
            "synth",
            "vmrd",
            "--bench-piles",
            "--scenes",
            "6",
            "--seed",
            "2001",
            "--size",
            "160x120",
            "--test-fraction",
            "1",
            "--out",
        ])
        .arg(&data)
        .assert()
        .success();
    data
}

#[test]
fn calibrates_writes_beside_the_weights_and_sim_bench_uses_it() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(root.path(), "net");
    let data = piles(root.path());
    let out = w.with_file_name("calibration.toml");
    let a = mtgrasp()
        .args(["calibrate", "--data"])
        .arg(&data)
        .args(["--image-set", "test", "--weights"])
        .arg(&w)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("reference 0.50 / 0.50"))
        .stdout(predicate::str::contains("chosen "));
    let stdout = String::from_utf8_lossy(&a.get_output().stdout).into_owned();
    let c = Calibration::read(&out).unwrap();
    // From the grids, and the chosen pair's scores are the ones printed.
    assert!((0.05..=0.95).contains(&c.relation_score_threshold), "{c:?}");
    assert!((0.05..=0.5).contains(&c.min_score), "{c:?}");
    assert_eq!(c.grasp_min_score, Some(0.01));
    let on = c.chosen_on.as_ref().unwrap();
    assert_eq!(on.images, 6);
    assert!(
        on.ia >= on.reference_ia,
        "the reference pair is one of the candidates"
    );
    let chosen = format!(
        "chosen {:.2} / {:.2}",
        c.relation_score_threshold, c.min_score
    );
    assert!(stdout.contains(&chosen), "{stdout}");

    // An existing file is kept unless --force.
    let before = std::fs::read(&out).unwrap();
    mtgrasp()
        .args(["calibrate", "--data"])
        .arg(&data)
        .arg("--weights")
        .arg(&w)
        .arg("--out")
        .arg(&out)
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "the output would replace a file that exists: pass --force",
        ));
    assert_eq!(std::fs::read(&out).unwrap(), before);

    // sim-bench with these weights plans at the calibrated gates and records them.
    let bench = root.path().join("bench");
    mtgrasp()
        .args([
            "sim-bench",
            "--perception",
            "model",
            "--tasks",
            "ss",
            "--objects",
            "2",
            "--trials",
            "1",
            "--max-moves",
            "1",
            "--size",
            "160x120",
            "--quiet",
            "--weights",
        ])
        .arg(&w)
        .arg("--out")
        .arg(&bench)
        .assert()
        .success();
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bench.join("sim-bench.json")).unwrap()).unwrap();
    let gate = run["config"]["min_score"].as_f64().unwrap();
    assert!((gate - f64::from(c.min_score)).abs() < 1e-6, "{run}");
    let grasp_gate = run["config"]["grasp_min_score"].as_f64().unwrap();
    assert!((grasp_gate - 0.01).abs() < 1e-6, "{run}");
    let recorded = run["other"]["calibration"].as_str().unwrap();
    assert!(recorded.contains("relation_score_threshold"), "{recorded}");
}

#[test]
fn bad_calibrations_and_arguments_are_clear_errors() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(root.path(), "net");
    let data = piles(root.path());
    // A malformed calibration beside the weights stops predict and sim-bench, naming it.
    let cal = w.with_file_name("calibration.toml");
    std::fs::write(&cal, "relation_score_threshold = 0.4\nmin_score = 7\n").unwrap();
    let image = data.join("JPEGImages").join("000001.jpg");
    let image = if image.is_file() {
        image
    } else {
        std::fs::read_dir(data.join("JPEGImages"))
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path()
    };
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&image)
        .arg("--out")
        .arg(root.path().join("pred"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("calibration.toml"))
        .stderr(predicate::str::contains("min_score must be in [0, 1]"));
    std::fs::remove_file(&cal).unwrap();
    let run = |extra: &[&str]| {
        mtgrasp()
            .args(["calibrate", "--data"])
            .arg(&data)
            .arg("--weights")
            .arg(&w)
            .args(extra)
            .assert()
            .failure()
    };
    run(&["--out", "x.toml", "--max-images", "0"])
        .stderr(predicate::str::contains("--max-images must be 1 to 100000"));
    run(&["--out", root.path().to_str().unwrap()]).stderr(predicate::str::contains("is a folder"));
    // Never onto its input, not even with --force.
    let before = std::fs::read(&w).unwrap();
    run(&["--force", "--out", w.to_str().unwrap()])
        .stderr(predicate::str::contains("would replace the input"));
    assert_eq!(std::fs::read(&w).unwrap(), before);
    mtgrasp()
        .args(["calibrate", "--data"])
        .arg(root.path().join("nowhere"))
        .arg("--weights")
        .arg(&w)
        .arg("--out")
        .arg(root.path().join("c.toml"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("nowhere"));
    assert!(!root.path().join("c.toml").exists());
}
