//! End-to-end tests of `mtgrasp predict`: any image size, folders, depth, a target's pick
//! plan, and clear errors for missing weights, missing depth and wrong images.

mod util;
use util::mtgrasp;

use mtgrasp_data::image_io::{DepthImage, RgbImage, save_depth_png_mm, save_depth_tiff, save_rgb};
use mtgrasp_model::{Device, InputMode, ModelConfig, MultiTaskNet};
use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn weights(dir: &Path, name: &str, cfg: &ModelConfig) -> PathBuf {
    let p = dir.join(name);
    MultiTaskNet::new(cfg, &Device::flex())
        .unwrap()
        .save(&p)
        .unwrap();
    p
}

/// A random-weight tiny VMRD network (64 px input) saved in `dir`.
fn tiny_vmrd_weights(dir: &Path) -> PathBuf {
    weights(
        dir,
        "vmrd.safetensors",
        &ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES),
    )
}

fn image(path: &Path, w: u32, h: u32) {
    let px: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i % w * 3 % 256) as u8, (i / w * 5 % 256) as u8, 90])
        .collect();
    save_rgb(path, &RgbImage::from_raw(w, h, px).unwrap()).unwrap();
}

#[test]
fn predicts_a_folder_of_any_size_with_a_pick_plan() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_vmrd_weights(root.path());
    let imgs = root.path().join("imgs");
    std::fs::create_dir_all(&imgs).unwrap();
    image(&imgs.join("00001.jpg"), 120, 80);
    image(&imgs.join("00002.png"), 50, 90);
    let out = root.path().join("out");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&imgs)
        .args([
            "--target",
            "cup",
            "--grasp-threshold",
            "0",
            "--object-threshold",
            "0",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("00001:"))
        .stdout(predicate::str::contains("preprocess"))
        .stdout(predicate::str::contains("plan"));
    let records = mtgrasp_scene::read_predictions(&out.join("predictions.jsonl")).unwrap();
    assert_eq!(records.len(), 2);
    // Outputs are in each image's own pixels (a letterbox maps them back).
    let r = &records[1];
    assert_eq!(r.image, "00002");
    assert!(!r.grasps.is_empty());
    for g in &r.grasps {
        let (cx, cy) = (
            (g.corners[0][0] + g.corners[2][0]) / 2.0,
            (g.corners[0][1] + g.corners[2][1]) / 2.0,
        );
        assert!(
            (-30.0..80.0).contains(&cx) && (-30.0..120.0).contains(&cy),
            "{cx} {cy}"
        );
    }
    assert!(out.join("00001.png").is_file() && out.join("00002.png").is_file());
    assert!(out.join("00001.plan.json").is_file());
    // A class the network does not know is refused before any image is read.
    let other = root.path().join("other");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&imgs)
        .args(["--target", "spaceship", "--out"])
        .arg(&other)
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "unknown target class \"spaceship\"",
        ))
        .stderr(predicate::str::contains("known classes:"));
    assert!(!other.join("predictions.jsonl").exists());
}

/// `predict --target` and `plan --pred` on the predictions file it wrote share one
/// confident view, so they give the same plan (the same objects, order and relations).
#[test]
fn predict_and_plan_on_its_output_agree() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_vmrd_weights(root.path());
    let img = root.path().join("00001.png");
    image(&img, 96, 72);
    let predict = |out: &Path, min_score: &str| {
        mtgrasp()
            .args(["predict", "--weights"])
            .arg(&w)
            .arg("--image")
            .arg(&img)
            .args(["--target", "cup", "--object-threshold", "0"])
            .args(["--grasp-threshold", "0", "--min-score", min_score, "--out"])
            .arg(out)
            .assert()
            .success();
    };
    // A first run to find a threshold that keeps some objects and drops others.
    let all = root.path().join("all");
    predict(&all, "0");
    let records = mtgrasp_scene::read_predictions(&all.join("predictions.jsonl")).unwrap();
    let mut scores: Vec<f32> = records[0].objects.iter().map(|o| o.score).collect();
    assert!(scores.len() > 4, "{} objects", scores.len());
    scores.sort_by(f32::total_cmp);
    let min_score = format!("{}", scores[scores.len() / 2]);
    let out = root.path().join("out");
    predict(&out, &min_score);
    let pred = out.join("predictions.jsonl");
    let plan_out = mtgrasp()
        .args(["plan", "--pred"])
        .arg(&pred)
        .args(["--target", "cup", "--json", "--min-score", &min_score])
        .assert()
        .success();
    let from_plan: serde_json::Value =
        serde_json::from_slice(&plan_out.get_output().stdout).unwrap();
    let from_predict: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("00001.plan.json")).unwrap()).unwrap();
    assert_eq!(from_plan, from_predict);
    // Also for a target given by index (the record's numbering).
    let plan_index = mtgrasp()
        .args(["plan", "--pred"])
        .arg(&pred)
        .args(["--target", "0", "--json", "--min-score", &min_score])
        .assert()
        .success();
    let v: serde_json::Value = serde_json::from_slice(&plan_index.get_output().stdout).unwrap();
    assert_eq!(v["target_object"], 0);
}

/// A folder run goes on past an unreadable image, writes the predictions of the others,
/// leaves no older predictions file behind, and says so in its exit status; it never
/// writes into its input folder, and `--out` must be a folder.
#[test]
fn bad_images_in_a_folder_are_reported_and_outputs_never_overwrite_inputs() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_vmrd_weights(root.path());
    let imgs = root.path().join("imgs");
    std::fs::create_dir_all(&imgs).unwrap();
    image(&imgs.join("00001.png"), 80, 60);
    std::fs::write(imgs.join("00002.jpg"), b"\xff\xd8 not really a jpeg").unwrap();
    image(&imgs.join("00003.png"), 70, 50);
    let out = root.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("predictions.jsonl"), "{\"image\": \"old\"}\n").unwrap();
    let run_with = |out: &Path, extra: &[&str]| {
        mtgrasp()
            .args(["predict", "--weights"])
            .arg(&w)
            .arg("--image")
            .arg(&imgs)
            .arg("--out")
            .arg(out)
            .args(extra)
            .assert()
    };
    let run = |out: &Path| run_with(out, &[]);
    // A predictions file predict did not write is replaced only with --force.
    run(&out)
        .code(1)
        .stderr(predicate::str::contains("predictions.jsonl"))
        .stderr(predicate::str::contains("--force"));
    run_with(&out, &["--force"])
        .code(1)
        .stderr(predicate::str::contains("00002.jpg"))
        .stderr(predicate::str::contains(
            "1 of 3 image(s) could not be predicted",
        ));
    let records = mtgrasp_scene::read_predictions(&out.join("predictions.jsonl")).unwrap();
    let ids: Vec<&str> = records.iter().map(|r| r.image.as_str()).collect();
    assert_eq!(ids, ["00001", "00003"]);
    assert!(out.join("00003.png").is_file() && !out.join("00002.png").exists());
    // The image folder itself as --out is refused before anything is written.
    run(&imgs)
        .code(1)
        .stderr(predicate::str::contains("--out is the --image folder"));
    assert!(!imgs.join("00001.png.tmp").exists() && !imgs.join("predictions.jsonl").exists());
    // A file as --out.
    run(&imgs.join("00001.png"))
        .code(1)
        .stderr(predicate::str::contains("--out must be a folder"));
}

#[test]
fn depth_is_required_when_the_network_takes_it() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(
        root.path(),
        "rgd.safetensors",
        &ModelConfig::tiny_cornell(64, InputMode::Rgd),
    );
    let img = root.path().join("pcd0100r.png");
    image(&img, 100, 80);
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&img)
        .arg("--out")
        .arg(root.path().join("o1"))
        .assert()
        .code(1)
        .stderr(predicate::str::contains("depth"))
        .stderr(predicate::str::contains("pcd0100r.png"));
    // With the depth file it runs, and the Cornell id drops the `r`.
    let depth = root.path().join("pcd0100d.tiff");
    save_depth_tiff(&depth, &DepthImage::filled(100, 80, 0.7)).unwrap();
    let out = root.path().join("o2");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&img)
        .arg("--depth")
        .arg(&depth)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("pcd0100:"));
    assert!(out.join("pcd0100.png").is_file());
    // A depth image of another size is refused.
    let small = root.path().join("small.tiff");
    save_depth_tiff(&small, &DepthImage::filled(10, 10, 0.7)).unwrap();
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&img)
        .arg("--depth")
        .arg(&small)
        .arg("--out")
        .arg(root.path().join("o3"))
        .assert()
        .code(1)
        .stderr(predicate::str::contains("small.tiff"));
}

#[test]
fn bad_weights_and_images_are_named() {
    let root = tempfile::tempdir().unwrap();
    let img = root.path().join("a.png");
    image(&img, 64, 64);
    let run = |weights: &Path, image: &Path| {
        mtgrasp()
            .args(["predict", "--weights"])
            .arg(weights)
            .arg("--image")
            .arg(image)
            .arg("--out")
            .arg(root.path().join("o"))
            .assert()
            .code(1)
    };
    run(&root.path().join("nothing.safetensors"), &img)
        .stderr(predicate::str::contains("nothing.safetensors"))
        .stderr(predicate::str::contains("not found"));
    let empty = root.path().join("empty-run");
    std::fs::create_dir_all(&empty).unwrap();
    run(&empty, &img).stderr(predicate::str::contains("no weights"));
    let junk = root.path().join("junk.safetensors");
    std::fs::write(&junk, b"definitely not safetensors").unwrap();
    run(&junk, &img).stderr(predicate::str::contains("junk.safetensors"));
    let w = weights(
        root.path(),
        "rgb.safetensors",
        &ModelConfig::tiny_cornell(64, InputMode::Rgb),
    );
    // A grey (one-channel) PNG: the network takes colour.
    let grey = root.path().join("grey.png");
    save_depth_png_mm(&grey, &DepthImage::filled(64, 64, 0.5)).unwrap();
    run(&w, &grey)
        .stderr(predicate::str::contains("grey.png"))
        .stderr(predicate::str::contains("channel"));
    let truncated = root.path().join("cut.png");
    let bytes = std::fs::read(&img).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    run(&w, &truncated).stderr(predicate::str::contains("cut.png"));
}

/// The real files: a Cornell image with its depth TIFF (RG-D network), and the VMRD photos
/// (1040x780 and other sizes, multi-task network), with untrained networks.
#[test]
fn runs_on_the_real_cornell_sample_and_vmrd_photos() {
    let (Some(cornell), Some(photos)) = (
        mtgrasp_testutil::real_data("cornell"),
        mtgrasp_testutil::real_data("vmrd-photos"),
    ) else {
        return;
    };
    let root = tempfile::tempdir().unwrap();
    let rgd = weights(
        root.path(),
        "rgd.safetensors",
        &ModelConfig::tiny_cornell(64, InputMode::Rgd),
    );
    let out = root.path().join("cornell");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&rgd)
        .arg("--image")
        .arg(cornell.join("pcd0100r.png"))
        .arg("--depth")
        .arg(cornell.join("pcd0100d.tiff"))
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("pcd0100:"));
    let vmrd = weights(
        root.path(),
        "vmrd.safetensors",
        &ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES),
    );
    let out = root.path().join("photos");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&vmrd)
        .arg("--image")
        .arg(&photos)
        .args(["--target", "cup", "--out"])
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("4 image(s)"));
    let records = mtgrasp_scene::read_predictions(&out.join("predictions.jsonl")).unwrap();
    let ids: Vec<&str> = records.iter().map(|r| r.image.as_str()).collect();
    assert_eq!(ids, ["01076", "01121", "02382", "03574"]);
}

/// Without --weights, predict uses a built-in model of `models/`, chosen by the input: the
/// Cornell one with depth, the VMRD one without; both find grasps on a real Cornell image.
#[test]
fn built_in_models_are_chosen_by_the_input() {
    let root = tempfile::tempdir().unwrap();
    let cornell = mtgrasp_testutil::fixture("cornell");
    for (depth, model) in [(true, "models/cornell"), (false, "models/vmrd-sim")] {
        let out = root.path().join(model.replace('/', "-"));
        let mut cmd = mtgrasp();
        cmd.arg("predict")
            .arg("--image")
            .arg(cornell.join("pcd0177r.png"));
        if depth {
            cmd.arg("--depth").arg(cornell.join("pcd0177.txt"));
        }
        cmd.arg("--out")
            .arg(&out)
            .assert()
            .success()
            .stdout(predicate::str::contains(format!(
                "the built-in model {model}"
            )));
        let records = mtgrasp_scene::read_predictions(&out.join("predictions.jsonl")).unwrap();
        assert_eq!(records.len(), 1);
        assert!(!records[0].grasps.is_empty(), "{model}: no grasp");
    }
}
