//! End-to-end `mtgrasp eval cornell` on the real Cornell sample (`$MTGRASP_DATA/cornell`).
//!
//! The ground truth is read here directly from the `cpos` files (first rectangle without
//! NaN), independently of the data crate, to build predictions whose score is known.

mod util;
use util::mtgrasp;

use predicates::prelude::*;
use serde_json::{Value, json};
use std::path::Path;

macro_rules! require_data {
    () => {
        match mtgrasp_testutil::real_data("cornell") {
            Some(d) => d,
            None => return,
        }
    };
}

/// `(image id, first positive rectangle without NaN)` for every `pcdNNNNcpos.txt`, by id.
fn first_positives(dir: &Path) -> Vec<(String, Option<[[f64; 2]; 4]>)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        let Some(id) = name.strip_suffix("cpos.txt") else {
            continue;
        };
        let text = std::fs::read_to_string(dir.join(&name)).unwrap();
        let points: Vec<[f64; 2]> = text
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
                [v[0], v[1]]
            })
            .collect();
        let first = points
            .chunks_exact(4)
            .find(|c| c.iter().flatten().all(|v| v.is_finite()))
            .map(|c| [c[0], c[1], c[2], c[3]]);
        out.push((id.to_string(), first));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// A predictions file with one grasp an image: the ground truth moved by `(dx, dy)`.
fn write_predictions(path: &Path, gts: &[(String, Option<[[f64; 2]; 4]>)], dx: f64, dy: f64) {
    let mut text = String::new();
    for (id, gt) in gts {
        let grasps: Vec<Value> = gt
            .iter()
            .map(|c| json!({"corners": c.map(|[x, y]| [x + dx, y + dy]), "score": 0.9}))
            .collect();
        text.push_str(&json!({"image": id, "grasps": grasps}).to_string());
        text.push('\n');
    }
    std::fs::write(path, text).unwrap();
}

fn eval_json(args: &[&str]) -> Value {
    let out = mtgrasp()
        .args(["eval", "cornell"])
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        stdout.trim().lines().count(),
        1,
        "one JSON object: {stdout}"
    );
    serde_json::from_str(&stdout).unwrap()
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn ground_truth_copies_score_one_and_far_shifts_zero() {
    let dir = require_data!();
    let gts = first_positives(&dir);
    assert_eq!(gts.len(), 81);
    let with_positive = gts.iter().filter(|(_, g)| g.is_some()).count();
    let tmp = tempfile::tempdir().unwrap();
    let pred = tmp.path().join("pred.jsonl");

    write_predictions(&pred, &gts, 0.0, 0.0);
    let v = eval_json(&["--data", path_str(&dir), "--pred", path_str(&pred)]);
    assert_eq!(v["images"], 81);
    let expected = with_positive as f64 / 81.0;
    assert!(
        (v["accuracy"].as_f64().unwrap() - expected).abs() < 1e-12,
        "{v}"
    );
    let per_image = v["per_image"].as_array().unwrap();
    assert_eq!(per_image.len(), 81);
    for (entry, (id, gt)) in per_image.iter().zip(&gts) {
        assert_eq!(entry["image"], id.as_str());
        assert_eq!(entry["correct"], gt.is_some());
    }
    // the raster IoU of a rectangle with itself is 1 as well
    let v = eval_json(&[
        "--data",
        path_str(&dir),
        "--pred",
        path_str(&pred),
        "--raster-iou",
    ]);
    assert!((v["accuracy"].as_f64().unwrap() - expected).abs() < 1e-12);

    write_predictions(&pred, &gts, 1000.0, 0.0);
    let v = eval_json(&["--data", path_str(&dir), "--pred", path_str(&pred)]);
    assert_eq!(v["accuracy"].as_f64().unwrap(), 0.0);
    assert_eq!(v["correct"], 0);
}

#[test]
fn split_fold_scores_only_its_test_images_and_table_prints() {
    let dir = require_data!();
    let gts = first_positives(&dir);
    let tmp = tempfile::tempdir().unwrap();
    let pred = tmp.path().join("pred.jsonl");
    write_predictions(&pred, &gts, 0.0, 0.0);
    // a two-fold split written by hand in the documented format
    let mut split = String::from("# test split\nfold\tid\n");
    let mut fold1 = Vec::new();
    for (i, (id, _)) in gts.iter().enumerate() {
        split.push_str(&format!("{}\t{id}\n", i % 2));
        if i % 2 == 1 {
            fold1.push(id.clone());
        }
    }
    let split_file = tmp.path().join("split.tsv");
    std::fs::write(&split_file, split).unwrap();
    let v = eval_json(&[
        "--data",
        path_str(&dir),
        "--pred",
        path_str(&pred),
        "--split-file",
        path_str(&split_file),
        "--fold",
        "1",
    ]);
    let ids: Vec<&str> = v["per_image"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["image"].as_str().unwrap())
        .collect();
    assert_eq!(ids, fold1);

    // a fold past the end is an error
    mtgrasp()
        .args(["eval", "cornell", "--data", path_str(&dir), "--pred"])
        .arg(&pred)
        .arg("--split-file")
        .arg(&split_file)
        .args(["--fold", "7"])
        .assert()
        .failure()
        .stderr(predicates::str::contains("fold 7"));

    // the table, and a warning for a record of an image the set does not have
    let mut text = std::fs::read_to_string(&pred).unwrap();
    text.push_str("{\"image\": \"pcd9999\", \"grasps\": []}\n");
    std::fs::write(&pred, text).unwrap();
    mtgrasp()
        .args(["eval", "cornell", "--data", path_str(&dir), "--pred"])
        .arg(&pred)
        .assert()
        .success()
        .stdout(predicates::str::contains("accuracy"))
        .stdout(predicates::str::contains("images scored"))
        .stderr(predicates::str::contains("warning").and(predicates::str::contains("pcd9999")));
}

#[test]
fn missing_records_count_wrong_and_bad_files_are_errors() {
    let dir = require_data!();
    let gts = first_positives(&dir);
    let tmp = tempfile::tempdir().unwrap();
    let pred = tmp.path().join("pred.jsonl");
    let half: Vec<_> = gts.iter().step_by(2).cloned().collect();
    write_predictions(&pred, &half, 0.0, 0.0);
    let v = eval_json(&["--data", path_str(&dir), "--pred", path_str(&pred)]);
    let expected = half.iter().filter(|(_, g)| g.is_some()).count();
    assert_eq!(v["correct"], expected);
    assert_eq!(v["missing_predictions"], 81 - half.len());
    mtgrasp()
        .args(["eval", "cornell", "--data", path_str(&dir), "--pred"])
        .arg(&pred)
        .args(["--iou", "1.5"])
        .assert()
        .failure()
        .stderr(predicates::str::contains("IoU threshold"));

    std::fs::write(&pred, "{\"image\": \"pcd0100\"}\nnot json\n").unwrap();
    mtgrasp()
        .args(["eval", "cornell", "--data", path_str(&dir), "--pred"])
        .arg(&pred)
        .assert()
        .failure()
        .stderr(predicates::str::contains("error:").and(predicates::str::contains("pred.jsonl:2")));
    mtgrasp()
        .args(["eval", "cornell", "--data", path_str(&dir), "--pred"])
        .arg(tmp.path().join("absent.jsonl"))
        .assert()
        .failure()
        .stderr(predicates::str::contains("absent.jsonl"));
}
