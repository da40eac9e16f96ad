//! End-to-end `mtgrasp eval vmrd` on a tiny VMRD fixture written here as text, following
//! SPEC section 3 (Pascal VOC XML with `<index>`, `<father>`, `<children>`; grasp lines
//! `x1 y1 ... x4 y4 OBJ_INDEX`; 1-based boxes on disk).

mod util;
use util::mtgrasp;

use predicates::prelude::*;
use serde_json::{Value, json};
use std::path::Path;

/// `(class, index, 1-based box, fathers, children)`.
type Obj = (&'static str, u32, [i64; 4], &'static [u32], &'static [u32]);

const IMAGE_1: &[Obj] = &[
    ("box", 1, [11, 21, 200, 150], &[], &[2]),
    ("banana", 2, [101, 61, 260, 180], &[1], &[]),
    ("apple", 3, [401, 301, 480, 380], &[], &[]),
];
const IMAGE_2: &[Obj] = &[
    ("cup", 1, [51, 51, 150, 200], &[], &[]),
    ("Pen ", 2, [301, 101, 500, 140], &[], &[]),
];
const IMAGE_3: &[Obj] = &[("knife", 1, [51, 51, 250, 90], &[], &[])];

fn xml(id: &str, objects: &[Obj]) -> String {
    let mut s = format!(
        "<annotation>\n  <folder>VMRD</folder>\n  <filename>{id}.jpg</filename>\n  \
         <size><width>640</width><height>480</height><depth>3</depth></size>\n"
    );
    for (name, index, b, fathers, children) in objects {
        let nums = |v: &[u32]| {
            v.iter()
                .map(|n| format!("<num>{n}</num>"))
                .collect::<String>()
        };
        s.push_str(&format!(
            "  <object>\n    <name>{name}</name>\n    <pose>Unspecified</pose>\n    \
             <truncated>0</truncated>\n    <difficult>0</difficult>\n    \
             <bndbox><xmin>{}</xmin><ymin>{}</ymin><xmax>{}</xmax><ymax>{}</ymax></bndbox>\n    \
             <index>{index}</index>\n    <father>{}</father>\n    <children>{}</children>\n  </object>\n",
            b[0],
            b[1],
            b[2],
            b[3],
            nums(fathers),
            nums(children)
        ));
    }
    s.push_str("</annotation>\n");
    s
}

/// The grasp of an object: a horizontal 40x16 rectangle at its box centre (corners in
/// pixels as written in the file; p0 -> p1 along the opening).
fn grasp_of(b: [i64; 4]) -> [[f64; 2]; 4] {
    let cx = (b[0] + b[2]) as f64 / 2.0 - 1.0;
    let cy = (b[1] + b[3]) as f64 / 2.0 - 1.0;
    [
        [cx - 20.0, cy - 8.0],
        [cx + 20.0, cy - 8.0],
        [cx + 20.0, cy + 8.0],
        [cx - 20.0, cy + 8.0],
    ]
}

fn write_fixture(root: &Path) {
    for d in ["Annotations", "Grasps", "JPEGImages", "ImageSets/Main"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    for (id, objects) in [("00001", IMAGE_1), ("00002", IMAGE_2), ("00003", IMAGE_3)] {
        std::fs::write(root.join(format!("Annotations/{id}.xml")), xml(id, objects)).unwrap();
        let mut grasps = String::new();
        for (name, index, b, _, _) in objects {
            let c = grasp_of(*b);
            let coords: Vec<String> = c.iter().flatten().map(|v| format!("{v:.1}")).collect();
            // the real files carry a trailing class name: ignored
            grasps.push_str(&format!("{} {index} {}\n", coords.join(" "), name.trim()));
        }
        std::fs::write(root.join(format!("Grasps/{id}.txt")), grasps).unwrap();
        // the loader takes the size from <size>; the pixels are never read by eval
        std::fs::write(root.join(format!("JPEGImages/{id}.jpg")), b"").unwrap();
    }
    std::fs::write(root.join("ImageSets/Main/test.txt"), "00001\n00002\n").unwrap();
    std::fs::write(root.join("ImageSets/Main/trainval.txt"), "00003\n").unwrap();
}

/// One predicted object: the ground truth (0-based box), grasp turned by `turn` radians.
fn det(o: &Obj, score: f64, turn: f64) -> Value {
    let b = o.2;
    let g = grasp_of(b);
    let (cx, cy) = ((g[0][0] + g[2][0]) / 2.0, (g[0][1] + g[2][1]) / 2.0);
    let (s, c) = turn.sin_cos();
    let corners: Vec<[f64; 2]> = g
        .iter()
        .map(|[x, y]| {
            let (dx, dy) = (x - cx, y - cy);
            [cx + c * dx - s * dy, cy + s * dx + c * dy]
        })
        .collect();
    json!({
        "bbox": [b[0] - 1, b[1] - 1, b[2] - 1, b[3] - 1],
        "class": o.0.trim().to_lowercase(),
        "score": score,
        "grasp": {"corners": corners, "score": 0.9}
    })
}

fn write_lines(path: &Path, records: &[Value]) {
    let text: String = records.iter().map(|r| format!("{r}\n")).collect();
    std::fs::write(path, text).unwrap();
}

/// Perfect predictions (relations included) for images 1 and 2, grasps turned by `turn`.
fn perfect(turn: f64) -> Vec<Value> {
    vec![
        json!({"image": "00001",
               "objects": [det(&IMAGE_1[0], 0.9, turn), det(&IMAGE_1[1], 0.8, turn), det(&IMAGE_1[2], 0.7, turn)],
               "relations": [{"parent": 0, "child": 1, "score": 0.9}]}),
        json!({"image": "00002",
               "objects": [det(&IMAGE_2[0], 0.95, turn), det(&IMAGE_2[1], 0.85, turn)]}),
    ]
}

fn eval(root: &Path, pred: &Path, extra: &[&str]) -> Value {
    let out = mtgrasp()
        .args(["eval", "vmrd", "--data"])
        .arg(root)
        .arg("--pred")
        .arg(pred)
        .arg("--json")
        .args(extra)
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

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

#[test]
fn perfect_predictions_on_the_test_set() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("vmrd");
    write_fixture(&root);
    let pred = tmp.path().join("pred.jsonl");
    write_lines(&pred, &perfect(0.0));

    let v = eval(&root, &pred, &["--image-set", "test"]);
    assert_eq!(v["images"], 2);
    // reference rule: all 31 classes count, the 26 never detected with AP 0
    assert!((f(&v, "map_g") - 5.0 / 31.0).abs() < 1e-12, "{v}");
    assert!((f(&v, "map_od") - 1.0).abs() < 1e-12);
    assert_eq!((f(&v, "or"), f(&v, "op"), f(&v, "ia")), (1.0, 1.0, 1.0));
    assert_eq!(v["per_class"].as_array().unwrap().len(), 31);
    let counts = v["relations"]["by_object_count"].as_array().unwrap();
    let three = counts.iter().find(|c| c["objects"] == 3).unwrap();
    assert_eq!(
        (three["images"].clone(), three["images_correct"].clone()),
        (json!(1), json!(1))
    );

    let v = eval(
        &root,
        &pred,
        &["--image-set", "test", "--skip-classes-without-ground-truth"],
    );
    assert!((f(&v, "map_g") - 1.0).abs() < 1e-12);

    // all images: the knife of image 3 has no prediction
    let v = eval(&root, &pred, &["--skip-classes-without-ground-truth"]);
    assert_eq!(v["images"], 3);
    assert_eq!(v["missing_predictions"], 1);
    let knife = v["per_class"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["class"] == "knife")
        .unwrap();
    assert_eq!(knife["ap_g"], 0.0);
    assert!((f(&v, "map_g") - 5.0 / 6.0).abs() < 1e-12);
}

#[test]
fn wrong_grasps_fail_map_g_but_not_detection() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("vmrd");
    write_fixture(&root);
    let pred = tmp.path().join("pred.jsonl");
    // turned 90 degrees: IoU of a 40x16 with itself turned is 256 / 1024 = 0.25 - and
    // the angle test fails anyway
    write_lines(&pred, &perfect(std::f64::consts::FRAC_PI_2));
    let v = eval(
        &root,
        &pred,
        &["--image-set", "test", "--skip-classes-without-ground-truth"],
    );
    assert_eq!(f(&v, "map_g"), 0.0);
    assert!((f(&v, "map_od") - 1.0).abs() < 1e-12);
    // turned 20 degrees: still a good grasp
    write_lines(&pred, &perfect(20f64.to_radians()));
    let v = eval(
        &root,
        &pred,
        &["--image-set", "test", "--skip-classes-without-ground-truth"],
    );
    assert!((f(&v, "map_g") - 1.0).abs() < 1e-12);
}

#[test]
fn quirk_options_change_the_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("vmrd");
    write_fixture(&root);
    let pred = tmp.path().join("pred.jsonl");
    // image 2: the best cup detection has a bad grasp, the second a good one
    write_lines(
        &pred,
        &[json!({"image": "00002", "objects": [
            det(&IMAGE_2[0], 0.95, 1.2), det(&IMAGE_2[0], 0.9, 0.0), det(&IMAGE_2[1], 0.85, 0.0)
        ]})],
    );
    let cup = |v: &Value| {
        v["per_class"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["class"] == "cup")
            .unwrap()["ap_g"]
            .as_f64()
            .unwrap()
    };
    let base = ["--image-set", "test"];
    let v = eval(&root, &pred, &base);
    assert!((cup(&v) - 0.5).abs() < 1e-12, "{v}");
    let v = eval(
        &root,
        &pred,
        &[&base[..], &["--consume-on-box-match"]].concat(),
    );
    assert_eq!(cup(&v), 0.0);
    // image 1's classes were never detected: with the reference rule the box class is
    // simply AP 0; counting all ground truth changes nothing for a class never detected,
    // but the table and JSON say which rules were used
    let v = eval(
        &root,
        &pred,
        &[&base[..], &["--count-all-ground-truth"]].concat(),
    );
    assert_eq!(v["options"]["count_all_ground_truth"], true);
}

#[test]
fn table_warnings_and_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("vmrd");
    write_fixture(&root);
    let pred = tmp.path().join("pred.jsonl");
    let mut records = perfect(0.0);
    records.push(json!({"image": "99999", "objects": []}));
    write_lines(&pred, &records);
    mtgrasp()
        .args(["eval", "vmrd", "--data"])
        .arg(&root)
        .arg("--pred")
        .arg(&pred)
        .assert()
        .success()
        .stdout(predicate::str::contains("mAPg").and(predicate::str::contains("banana")))
        .stderr(predicate::str::contains("warning").and(predicate::str::contains("99999")));

    write_lines(
        &pred,
        &[
            json!({"image": "00001", "objects": [{"bbox": [0, 0, 10, 10], "class": "spoon", "score": 0.9}]}),
        ],
    );
    mtgrasp()
        .args(["eval", "vmrd", "--data"])
        .arg(&root)
        .arg("--pred")
        .arg(&pred)
        .assert()
        .failure()
        .stderr(predicate::str::contains("spoon").and(predicate::str::contains("00001")));

    mtgrasp()
        .args(["eval", "vmrd", "--data"])
        .arg(&root)
        .arg("--pred")
        .arg(&pred)
        .args(["--image-set", "val"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("val"));
}
