//! End-to-end tests of `mtgrasp export` and `mtgrasp bench`, and of `--backend ort` in a
//! build without the feature.

mod util;
use util::mtgrasp;

use mtgrasp_model::{Device, InputMode, ModelConfig, MultiTaskNet};
use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn tiny_cornell_weights(dir: &Path) -> PathBuf {
    let p = dir.join("cornell.safetensors");
    MultiTaskNet::new(
        &ModelConfig::tiny_cornell(64, InputMode::Rgd),
        &Device::flex(),
    )
    .unwrap()
    .save(&p)
    .unwrap();
    p
}

#[test]
fn export_writes_an_onnx_model_and_refuses_bad_outputs() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_cornell_weights(root.path());
    let out = root.path().join("net.onnx");
    mtgrasp()
        .args(["export", "--weights"])
        .arg(&w)
        .arg("--out")
        .arg(&out)
        .assert()
        .success()
        .stdout(predicate::str::contains("outputs gd_s32, gd_s16"));
    let bytes = std::fs::read(&out).unwrap();
    // ModelProto field 1 (ir_version, varint) = 8 comes first
    assert_eq!(&bytes[..2], &[0x08, 0x08]);
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    // no temporary files left beside it
    let names: Vec<_> = std::fs::read_dir(root.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");

    mtgrasp()
        .args(["export", "--weights"])
        .arg(&w)
        .arg("--out")
        .arg(root.path())
        .assert()
        .failure()
        .stderr(predicate::str::contains("is a folder"));
    mtgrasp()
        .args(["export", "--weights"])
        .arg(&w)
        .arg("--out")
        .arg(&w)
        .assert()
        .failure()
        .stderr(predicate::str::contains("would replace the input"));
    mtgrasp()
        .args(["export", "--opset", "9", "--weights"])
        .arg(&w)
        .arg("--out")
        .arg(root.path().join("old.onnx"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("opset 9 is not supported"));
    assert!(!root.path().join("old.onnx").exists());
}

/// `--backend ort` runs where the binary has ONNX Runtime and the library is found (the
/// test build has it: the cli crate's dev-dependencies turn on mtgrasp-infer/ort), and
/// otherwise fails saying how to get it: the build feature or the library.
#[test]
fn predict_with_ort_runs_or_says_how_to_get_it() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_cornell_weights(root.path());
    let img = util::fixture("cornell/pcd0177r.png");
    let depth = util::fixture("cornell/pcd0177.txt");
    let out = root.path().join("out");
    let output = mtgrasp()
        .args(["predict", "--backend", "ort", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&img)
        .arg("--depth")
        .arg(&depth)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    if output.status.success() {
        assert!(out.join("predictions.jsonl").is_file());
    } else {
        assert!(
            stderr.contains("--features ort") || stderr.contains("ORT_DYLIB_PATH"),
            "{stderr}"
        );
    }
    mtgrasp()
        .args(["predict", "--backend", "tensorrt", "--weights"])
        .arg(&w)
        .arg("--image")
        .arg(&img)
        .assert()
        .failure()
        .stderr(predicate::str::contains("use burn or ort"));
}

#[test]
fn bench_prints_the_table_and_checks_its_flags() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_cornell_weights(root.path());
    mtgrasp()
        .args([
            "bench",
            "--batch",
            "1,2",
            "--runs",
            "2",
            "--warmup",
            "0",
            "--train-batch",
            "1",
            "--python",
            "none",
            "--config",
        ])
        .arg(&w)
        .assert()
        .success()
        .stdout(predicate::str::contains("| forward, burn flex | 1 |"))
        .stdout(predicate::str::contains("| forward, burn flex | 2 |"))
        .stdout(predicate::str::contains(
            "| training step, burn flex (Adam) | 1 |",
        ))
        .stdout(predicate::str::contains("conv FLOPs per image"))
        .stdout(predicate::str::contains("| burn flex |"))
        // `--python none` neither starts nor mentions PyTorch (issue #29)
        .stdout(predicate::str::contains("PyTorch eager").not());
    for (flag, value, message) in [
        ("--batch", "0", "1..=64"),
        ("--runs", "0", "1..=1000"),
        ("--size", "100", "multiple of 32"),
        ("--threads", "0", "1..=256"),
    ] {
        mtgrasp()
            .args(["bench", "--python", "none", flag, value, "--config"])
            .arg(&w)
            .assert()
            .failure()
            .stderr(predicate::str::contains(message));
    }
}

/// An interpreter that speaks the twin's `--turns` protocol (benches/README.md) without
/// torch: `script` is the body of a shell script that ignores its arguments.
#[cfg(unix)]
fn fake_python(dir: &Path, name: &str, script: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(&p, format!("#!/bin/sh\n{script}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    p
}

#[cfg(unix)]
#[test]
fn bench_times_the_twin_in_turns_and_reports_how_it_failed() {
    let root = tempfile::tempdir().unwrap();
    let w = tiny_cornell_weights(root.path());
    let bench = |python: &Path| {
        let mut c = mtgrasp();
        c.args([
            "bench",
            "--batch",
            "1,2",
            "--runs",
            "3",
            "--warmup",
            "1",
            "--train-batch",
            "1",
            "--python",
        ])
        .arg(python)
        .arg("--config")
        .arg(&w);
        c
    };
    // answers every forward with 4.5 ms, then the report; the log shows the requests
    let log = root.path().join("requests.log");
    let ok = fake_python(
        root.path(),
        "ok.sh",
        &format!(
            r#"echo '{{"torch": "fake", "threads": 1, "size": 64, "onnx_check": null}}'
while read -r line; do
  echo "$line" >> '{}'
  case "$line" in
    forward*) echo '{{"ms": 4.5}}' ;;
    finish) echo '{{"torch": "fake", "forward_ms": null, "train_step_ms": {{"batch": 1, "median": 9.5, "min": 9.0, "max": 10.0, "runs": 1}}, "sgemm_gflops": 1.0, "onnx_check": null}}'; exit 0 ;;
  esac
done"#,
            log.display()
        ),
    );
    bench(&ok)
        .assert()
        .success()
        .stdout(predicate::str::contains(
            "| forward, PyTorch eager | 1 | 4.5 | 4.5 | 4.5 | 1.00x |",
        ))
        .stdout(predicate::str::contains(
            "| forward, PyTorch eager | 2 | 4.5 | 4.5 | 4.5 | 1.00x |",
        ))
        .stdout(predicate::str::contains(
            "| training step, PyTorch eager (Adam) | 1 | 9.5 | 9.0 | 10.0 | 1.00x |",
        ));
    // (1 warm-up + 3 runs) x (an untimed call + a timed one) per batch, then finish
    let requests = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = requests.lines().collect();
    assert_eq!(lines.len(), 17, "{requests}");
    assert!(lines[..8].iter().all(|l| *l == "forward 1"), "{requests}");
    assert!(lines[8..16].iter().all(|l| *l == "forward 2"), "{requests}");
    assert_eq!(lines[16], "finish");

    // the rows say why PyTorch has no time, the closing note what the twin printed
    for (name, script, row, note) in [
        (
            "no-torch.sh",
            "echo 'torch is not installed: pip install torch' >&2; exit 3",
            "n/a: PyTorch not timed: torch is not installed",
            "PyTorch not timed",
        ),
        (
            "check.sh",
            r#"echo '{"onnx_check": {"ok": false, "max_abs_diff": 0.5}}'; exit 4"#,
            "n/a: the PyTorch twin's outputs differ from the exported graph",
            "\"max_abs_diff\":0.5",
        ),
        (
            "dies.sh",
            r#"echo '{"onnx_check": null}'; read -r line; echo 'killed by the test' >&2; exit 1"#,
            "n/a: the PyTorch twin stopped",
            "killed by the test",
        ),
    ] {
        let python = fake_python(root.path(), name, script);
        bench(&python)
            .assert()
            .success()
            .stdout(predicate::str::contains("| forward, burn flex | 1 |"))
            .stdout(predicate::str::contains(row))
            .stderr(predicate::str::contains(note));
    }
}
