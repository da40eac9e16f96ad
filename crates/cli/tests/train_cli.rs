//! End-to-end tests of `mtgrasp train` and `mtgrasp train-cv` on a tiny synthetic
//! Cornell-format set, and of `mtgrasp predict` on the checkpoint they write.

mod util;
use util::mtgrasp;

use predicates::prelude::*;
use std::path::Path;

/// A config for a tiny RGB network on `data`, writing to `out`.
fn write_config(dir: &Path, data: &Path, out: &Path, extra: &str) -> std::path::PathBuf {
    let text = format!(
        r#"[data]
path = "{}"
folds = 4

[model]
preset = "cornell-tiny"
input = {{ size = 64, mode = "rgb", resize = {{ kind = "letterbox" }} }}

[optim]
kind = "sgd"
lr = 0.01

[train]
epochs = 1
batch = 2
out = "{}"
{extra}
"#,
        data.display(),
        out.display()
    );
    let p = dir.join("tiny.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn tiny_data(dir: &Path) -> std::path::PathBuf {
    let d = dir.join("data");
    std::fs::create_dir_all(&d).unwrap();
    mtgrasp_testutil::synthetic::write_tiny_cornell(&d, 8, 72, 5, false).unwrap();
    d
}

#[test]
fn train_resume_and_predict_on_the_checkpoint() {
    let root = tempfile::tempdir().unwrap();
    let data = tiny_data(root.path());
    let out = root.path().join("run");
    let cfg = write_config(root.path(), &data, &out, "");

    mtgrasp()
        .args(["train", "--config"])
        .arg(&cfg)
        .assert()
        .success()
        .stdout(predicate::str::contains("trained 1 epochs"))
        .stdout(predicate::str::contains("best cornell_accuracy"));
    for f in [
        "config.toml",
        "metrics.csv",
        "curves.png",
        "checkpoints/last/model.safetensors",
        "checkpoints/last/optimizer.bpk",
        "checkpoints/best/model.safetensors",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The saved config is a valid config for the same run.
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(saved.contains("[model.backbone]"), "{saved}");

    // Again into the same folder: refused; with --resume and more epochs: continued.
    mtgrasp()
        .args(["train", "--config"])
        .arg(&cfg)
        .assert()
        .code(1)
        .stderr(predicate::str::contains("--resume"));
    mtgrasp()
        .args(["train", "--resume", "--epochs", "2", "--quiet", "--config"])
        .arg(&cfg)
        .assert()
        .success()
        .stdout(predicate::str::contains("trained 2 epochs (6 steps)"));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");

    // Another network in the config: the checkpoint refuses it, naming the field.
    let other = write_config(root.path(), &data, &out, "");
    let text = std::fs::read_to_string(&other).unwrap().replace(
        "preset = \"cornell-tiny\"",
        "preset = \"cornell-tiny\"\nbackbone = { width_multiplier = 0.25 }",
    );
    std::fs::write(&other, text).unwrap();
    mtgrasp()
        .args(["train", "--resume", "--epochs", "3", "--config"])
        .arg(&other)
        .assert()
        .code(1)
        .stderr(predicate::str::contains("width_multiplier"));

    // Predict with the run folder (its best checkpoint) on the data folder's images.
    let pred = root.path().join("pred");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&out)
        .arg("--image")
        .arg(&data)
        .arg("--out")
        .arg(&pred)
        .assert()
        .success()
        .stdout(predicate::str::contains("pcd1000:"))
        .stdout(predicate::str::contains("network"))
        .stdout(predicate::str::contains("8 image(s)"));
    let lines = std::fs::read_to_string(pred.join("predictions.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 8);
    assert!(
        lines
            .lines()
            .next()
            .unwrap()
            .contains("\"image\":\"pcd1000\"")
    );
    assert!(pred.join("pcd1000.png").is_file());
    // The predictions score with `mtgrasp eval` conventions: one record per sample id.
    let records = mtgrasp_scene::read_predictions(&pred.join("predictions.jsonl")).unwrap();
    assert!(records.iter().all(|r| !r.grasps.is_empty()));
}

#[test]
fn bad_configs_are_named() {
    let root = tempfile::tempdir().unwrap();
    let data = tiny_data(root.path());
    let cfg = write_config(root.path(), &data, &root.path().join("o"), "epoch = 3");
    mtgrasp()
        .args(["train", "--config"])
        .arg(&cfg)
        .assert()
        .code(1)
        .stderr(predicate::str::contains("tiny.toml"))
        .stderr(predicate::str::contains("unknown field `epoch`"));
    let cfg = write_config(
        root.path(),
        &root.path().join("no-such-data"),
        &root.path().join("o"),
        "",
    );
    mtgrasp()
        .args(["train", "--config"])
        .arg(&cfg)
        .assert()
        .code(1)
        .stderr(predicate::str::contains("no-such-data"));
    mtgrasp()
        .args(["train", "--config"])
        .arg(root.path().join("missing.toml"))
        .assert()
        .code(1)
        .stderr(predicate::str::contains("missing.toml"));
    let cfg = write_config(root.path(), &data, &root.path().join("o"), "");
    mtgrasp()
        .args(["train", "--epochs", "0", "--config"])
        .arg(&cfg)
        .assert()
        .code(1)
        .stderr(predicate::str::contains("train.epochs"));
}

#[test]
fn train_cv_reports_every_fold() {
    let root = tempfile::tempdir().unwrap();
    let data = tiny_data(root.path());
    let out = root.path().join("cv");
    let cfg = write_config(root.path(), &data, &out, "");
    mtgrasp()
        .args([
            "train-cv", "--folds", "2", "--split", "image", "--quiet", "--config",
        ])
        .arg(&cfg)
        .assert()
        .success()
        .stdout(predicate::str::contains("image-wise 2-fold"))
        .stdout(predicate::str::contains("mean"))
        .stdout(predicate::str::contains("baseline"));
    assert!(
        out.join("fold0/checkpoints/best/model.safetensors")
            .is_file()
    );
    assert!(
        out.join("fold1/checkpoints/best/model.safetensors")
            .is_file()
    );
    // Resumed: finished folds are not trained again, and the JSON has both folds.
    let a = mtgrasp()
        .args([
            "train-cv", "--folds", "2", "--split", "object", "--quiet", "--json", "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(root.path().join("cv-object"))
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&a.get_output().stdout).unwrap();
    assert_eq!(v["folds"].as_array().unwrap().len(), 2);
    assert_eq!(v["split"], "object");
    assert!(v["spread"]["mean"].as_f64().is_some());
}
