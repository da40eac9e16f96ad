//! Issue #29 end to end: broken images are refused by `predict` naming the file (finding
//! 5), `--device` naming a missing wgpu adapter fails with the adapters found instead of a
//! panic inside the GPU stack (finding 3), `bench` refuses a run that cannot fit in memory
//! before allocating it (finding 8), and the small ones of finding 10: `--weights
//! /dev/zero`, "in -0 ms", `bench --python none` mentioning PyTorch.

mod util;
use util::mtgrasp;

use mtgrasp_model::{Device, InputMode, ModelConfig, MultiTaskNet};
use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn weights(dir: &Path, cfg: &ModelConfig) -> PathBuf {
    let p = dir.join("net.safetensors");
    MultiTaskNet::new(cfg, &Device::flex())
        .unwrap()
        .save(&p)
        .unwrap();
    p
}

#[test]
fn predict_refuses_a_cut_jpeg_naming_it_and_never_prints_negative_zero() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(
        root.path(),
        &ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES),
    );
    let imgs = root.path().join("imgs");
    std::fs::create_dir_all(&imgs).unwrap();
    let whole = mtgrasp_testutil::textured_jpeg(320, 240, false);
    std::fs::write(imgs.join("00001.jpg"), &whole[..whole.len() / 2]).unwrap();
    let mut big = whole.clone();
    let sof = big.windows(2).position(|m| m == [0xFF, 0xC0]).unwrap();
    big[sof + 5..sof + 7].copy_from_slice(&2000u16.to_be_bytes());
    big[sof + 7..sof + 9].copy_from_slice(&2000u16.to_be_bytes());
    std::fs::write(imgs.join("00002.jpg"), &big).unwrap();
    let out = root.path().join("out");
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&imgs)
        .arg("--out")
        .arg(&out)
        .assert()
        .code(1)
        .stderr(predicate::str::contains("00001.jpg"))
        .stderr(predicate::str::contains("truncated JPEG"))
        .stderr(predicate::str::contains("00002.jpg"))
        .stderr(predicate::str::contains("claims 2000x2000"))
        .stdout(predicate::str::contains("-0 ms").not())
        .stdout(predicate::str::contains("in 0 ms"));
}

#[test]
fn weights_that_are_a_device_are_not_a_folder() {
    let root = tempfile::tempdir().unwrap();
    let img = root.path().join("a.jpg");
    std::fs::write(&img, mtgrasp_testutil::textured_jpeg(64, 48, false)).unwrap();
    mtgrasp()
        .args(["predict", "--weights", "/dev/zero", "--image"])
        .arg(&img)
        .arg("--out")
        .arg(root.path().join("out"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("not a weights file or folder"))
        .stderr(predicate::str::contains("in this folder").not());
}

#[test]
fn a_missing_wgpu_adapter_is_an_error_listing_the_adapters_not_a_panic() {
    for device in ["wgpu:99", "wgpu:1"] {
        let a = mtgrasp()
            .args(["serve", "--addr", "127.0.0.1:0", "--device", device])
            .timeout(std::time::Duration::from_secs(120))
            .assert()
            .failure();
        let out = a.get_output();
        let stderr = String::from_utf8_lossy(&out.stderr);
        if device == "wgpu:1" && stderr.is_empty() {
            continue; // a machine with two discrete GPUs serves (cannot happen here)
        }
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            stderr.contains("no such wgpu adapter")
                && (stderr.contains("the adapters found") || stderr.contains("found no adapter")),
            "{stderr}"
        );
    }
}

#[test]
fn bench_refuses_a_run_beyond_the_memory_it_has() {
    mtgrasp()
        .args([
            "bench",
            "--config",
            "vmrd-paper",
            "--size",
            "2048",
            "--batch",
            "64",
        ])
        .args(["--python", "none", "--runs", "1", "--warmup", "0"])
        .timeout(std::time::Duration::from_secs(300))
        .assert()
        .failure()
        .stderr(predicate::str::contains("GiB of memory"))
        .stderr(predicate::str::contains("more than"))
        .stderr(predicate::str::contains("--batch"));
}

#[test]
fn bench_without_python_neither_starts_nor_mentions_pytorch() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(root.path(), &ModelConfig::tiny_cornell(64, InputMode::Rgd));
    mtgrasp()
        .args([
            "bench",
            "--runs",
            "1",
            "--warmup",
            "0",
            "--train-batch",
            "1",
        ])
        .args(["--python", "none", "--config"])
        .arg(&w)
        .assert()
        .success()
        .stdout(predicate::str::contains("| forward, burn flex | 1 |"))
        .stdout(predicate::str::contains("PyTorch eager").not())
        .stderr(predicate::str::contains("PyTorch").not());
}
