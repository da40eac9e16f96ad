//! End-to-end tests of `mtgrasp plan` on predictions files written by hand.

mod util;
use util::mtgrasp;

use predicates::prelude::*;
use std::path::{Path, PathBuf};

/// `mtgrasp plan --pred PRED ARGS...`, run.
fn plan(pred: &Path, args: &[&str]) -> assert_cmd::assert::Assert {
    mtgrasp()
        .args(["plan", "--pred"])
        .arg(pred)
        .args(args)
        .assert()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A knife (2) on toothpaste (1) on a box (0), and a loose cup (3) without a grasp; the
/// box also claims the cup lies on it with a weak score in the other direction, making a
/// cycle 0 -> 3 -> 0 that the planner must break.
const STACK: &str = r#"{"image": "00001", "grasps": [{"corners": [[100,95],[140,95],[140,105],[100,105]], "score": 0.9, "class": "knife"}], "objects": [
 {"bbox": [10, 10, 300, 300], "class": "box", "score": 0.95, "grasp": {"corners": [[20,150],[60,150],[60,170],[20,170]], "score": 0.7}, "children": ["toothpaste"], "parents": []},
 {"bbox": [50, 50, 200, 120], "class": "toothpaste", "score": 0.9, "grasp": {"corners": [[60,80],[90,80],[90,90],[60,90]], "score": 0.8}, "children": ["knife"], "parents": ["box"]},
 {"bbox": [60, 90, 180, 110], "class": "knife", "score": 0.85, "grasp": {"corners": [[100,95],[140,95],[140,105],[100,105]], "score": 0.9}, "children": [], "parents": ["toothpaste"]},
 {"bbox": [250, 250, 320, 320], "class": "cup", "score": 0.8, "grasp": null}],
 "relations": [{"parent": 0, "child": 1, "score": 0.9}, {"parent": 1, "child": 2, "score": 0.8},
               {"parent": 0, "child": 3, "score": 0.6}, {"parent": 3, "child": 0, "score": 0.3}],
 "some_future_field": true}
"#;

#[test]
fn json_plan_for_a_three_level_stack() {
    let dir = tempfile::tempdir().unwrap();
    let pred = write(dir.path(), "p.jsonl", &STACK.replace('\n', " "));
    let out = plan(&pred, &["--target", "box", "--json"])
        .success()
        .get_output()
        .stdout
        .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["image"], "00001");
    assert_eq!(v["target_visible"], true);
    // The cup lies on the box too (0 -> 3 kept, 3 -> 0 dropped). Free at the start: the
    // knife (0.85) and the cup (0.8); the knife scores higher.
    assert_eq!(v["order"], serde_json::json!([2, 1, 3, 0]));
    assert_eq!(v["steps"][0]["class"], "knife");
    assert_eq!(v["steps"][0]["reason"], "above_target");
    assert_eq!(
        v["steps"][0]["grasp"],
        serde_json::json!([[100.0, 95.0], [140.0, 95.0], [140.0, 105.0], [100.0, 105.0]])
    );
    assert_eq!(v["steps"][2]["grasp"], serde_json::Value::Null);
    assert_eq!(v["steps"][3]["reason"], "target");
    assert_eq!(v["dropped_relations"][0]["relation"]["parent"], 3);
    assert_eq!(
        v["dropped_relations"][0]["cycle"],
        serde_json::json!([0, 3, 0])
    );
}

#[test]
fn text_plan_names_steps_grasps_and_dropped_relations() {
    let dir = tempfile::tempdir().unwrap();
    let pred = write(dir.path(), "p.jsonl", &STACK.replace('\n', " "));
    plan(&pred, &["--target", "toothpaste"])
        .success()
        .stdout(predicate::str::contains("pick order: 2 -> 1"))
        .stdout(predicate::str::contains(
            "1. object 2 knife (score 0.85): lies on the target; grasp (100.0, 95.0) (140.0, 95.0) (140.0, 105.0) (100.0, 105.0)",
        ))
        .stdout(predicate::str::contains("2. object 1 toothpaste"))
        .stdout(predicate::str::contains("to break the cycle 0 on 3 on 0"));
    // By index: the cup (3), which has no grasp.
    plan(&pred, &["--target", "3"])
        .success()
        .stdout(predicate::str::contains("no grasp detected"));
}

#[test]
fn invisible_target_proposes_what_to_remove() {
    let dir = tempfile::tempdir().unwrap();
    let pred = write(dir.path(), "p.jsonl", &STACK.replace('\n', " "));
    // Last seen under the toothpaste: remove the knife, then the toothpaste.
    let out = plan(
        &pred,
        &[
            "--target",
            "watch",
            "--last-seen",
            "55,55,195,100",
            "--json",
        ],
    )
    .success()
    .get_output()
    .stdout
    .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["target_visible"], false);
    // The box covers the last-seen box as fully as the toothpaste does: the toothpaste is
    // higher in the pile, so it is the one to look under, the knife on it first.
    assert_eq!(v["order"], serde_json::json!([2, 1]));
    assert_eq!(v["steps"][0]["reason"], "above_candidate");
    assert_eq!(v["steps"][1]["reason"], "covers_last_seen");
    plan(&pred, &["--target", "watch"])
        .success()
        .stdout(predicate::str::contains(
            "target \"watch\" not visible; remove object 2 (knife) first",
        ));
}

#[test]
fn record_choice_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let two = format!("{}\n{{\"image\": \"00002\"}}\n", STACK.replace('\n', " "));
    let pred = write(dir.path(), "two.jsonl", &two);
    plan(&pred, &["--target", "box"])
        .failure()
        .stderr(predicate::str::contains(
            "has 2 records: pass --image ID (e.g. 00001, 00002)",
        ));
    plan(&pred, &["--target", "box", "--image", "00009"])
        .failure()
        .stderr(predicate::str::contains("no record for image \"00009\""));
    // A record with no detections at all: the target is simply not visible.
    plan(&pred, &["--target", "box", "--image", "00002"])
        .success()
        .stdout(predicate::str::contains("nothing is detected"));
    plan(&pred, &["--target", "7", "--image", "00001"])
        .failure()
        .stderr(predicate::str::contains("target object 7 does not exist"));
    // An empty predictions file.
    let empty = write(dir.path(), "empty.jsonl", "");
    plan(&empty, &["--target", "box"])
        .failure()
        .stderr(predicate::str::contains("no records"));
    // A malformed line names the file and the line.
    let bad = write(
        dir.path(),
        "bad.jsonl",
        "{\"image\": \"a\"}\n{\"image\": 3}\n",
    );
    plan(&bad, &["--target", "box", "--image", "a"])
        .failure()
        .stderr(predicate::str::contains("bad.jsonl:2:"));
    plan(&pred, &["--target", "box", "--last-seen", "1,2,3"]).failure();
    // A class that is neither a VMRD class nor in the file is an error, as on predict.
    plan(&pred, &["--target", "spaceship", "--image", "00001"])
        .failure()
        .stderr(predicate::str::contains(
            "unknown target class \"spaceship\"",
        ));
    plan(&dir.path().join("missing.jsonl"), &["--target", "box"])
        .failure()
        .stderr(predicate::str::contains("missing.jsonl"));
}

/// The README's example (`examples/plan/`): a screwdriver on a remote controller, both on
/// a notebook; reaching the notebook takes the screwdriver, then the remote.
#[test]
fn readme_example_plan() {
    let pred = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/plan/predictions.jsonl");
    let out = plan(&pred, &["--target", "notebook", "--json"])
        .success()
        .get_output()
        .stdout
        .clone();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["image"], "01121");
    assert_eq!(v["order"], serde_json::json!([2, 1, 0]));
    let classes: Vec<&str> = v["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["class"].as_str().unwrap())
        .collect();
    assert_eq!(classes, ["screwdriver", "remote controller", "notebook"]);
}

#[test]
fn min_score_leaves_weak_objects_out_and_keeps_the_record_indices() {
    let dir = tempfile::tempdir().unwrap();
    // The knife (object 2) scores 0.2: below the default --min-score 0.25.
    let weak = STACK.replace('\n', " ").replace(
        r#""class": "knife", "score": 0.85"#,
        r#""class": "knife", "score": 0.2"#,
    );
    let pred = write(dir.path(), "weak.jsonl", &weak);
    let order = |extra: &[&str]| -> serde_json::Value {
        let out = plan(&pred, &[&["--target", "box", "--json"][..], extra].concat())
            .success()
            .get_output()
            .stdout
            .clone();
        serde_json::from_slice::<serde_json::Value>(&out).unwrap()["order"].clone()
    };
    // Without the knife; the cup keeps its index 3 although it is the third object shown.
    assert_eq!(order(&[]), serde_json::json!([1, 3, 0]));
    // With every object: the cup (0.8) is now picked before the weak knife.
    assert_eq!(
        order(&["--min-score", "0"]),
        serde_json::json!([3, 2, 1, 0])
    );
    plan(&pred, &["--target", "2"])
        .failure()
        .stderr(predicate::str::contains(
            "object 2 (knife) scores 0.200, not above --min-score 0.25",
        ));
    plan(&pred, &["--target", "box", "--min-score", "1.5"])
        .failure()
        .stderr(predicate::str::contains("--min-score must be in [0, 1]"));
}
