//! `mtgrasp serve` as a process: it prints its address, answers HTTP on loopback, and
//! stops cleanly on SIGTERM.

use mtgrasp_model::{Device, ModelConfig, MultiTaskNet};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

#[test]
fn serve_answers_on_loopback_and_stops_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let w = dir.path().join("tiny.safetensors");
    MultiTaskNet::new(
        &ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES),
        &Device::flex(),
    )
    .unwrap()
    .save(&w)
    .unwrap();
    let mut child = Command::new(assert_cmd::cargo::cargo_bin("mtgrasp"))
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--max-queue",
            "4",
            "--weights",
        ])
        .arg(&w)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let url = line
        .trim()
        .strip_prefix("listening on http://")
        .unwrap_or_else(|| panic!("first line: {line:?}"));
    let client = mtgrasp_serve::Client::new(url.parse().unwrap());
    let m = client.model().unwrap();
    assert_eq!(m.input_size, 64);
    assert_eq!(m.limits["max_queue"], 4);
    let r = client.get("/healthz").unwrap();
    assert_eq!(r.status, 200);
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    line.clear();
    out.read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "stopped");
}
