//! `mtgrasp sim-bench`'s run folder: every trial's record is on disk the moment the trial
//! ends, a killed run finishes with `--resume` to the records and table of a run never
//! interrupted, a folder of another run or with other files is refused, and the flags'
//! ranges are the real ones.

mod util;

use predicates::prelude::*;
use std::path::Path;
use std::time::{Duration, Instant};
use util::mtgrasp;

/// 2-object stacking trials at 160x120, one worker (a fraction of a second each).
const RUN: [&str; 14] = [
    "sim-bench",
    "--perception",
    "oracle",
    "--tasks",
    "ss",
    "--objects",
    "2",
    "--size",
    "160x120",
    "--seed",
    "5",
    "--threads",
    "1",
    "--quiet",
];

fn bench(out: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    mtgrasp()
        .args(RUN)
        .arg("--out")
        .arg(out)
        .args(extra)
        .assert()
}

/// The records without their wall times (the only thing a seed does not decide).
fn records(out: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["seconds"] = serde_json::Value::Null;
            v
        })
        .collect()
}

/// The table without the time per trial.
fn table(out: &Path) -> String {
    let t = std::fs::read_to_string(out.join("table.md")).unwrap();
    t.lines()
        .map(|l| l.rsplit_once(", ").map_or(l, |(a, _)| a))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn a_killed_run_resumes_to_the_uninterrupted_records_and_table() {
    let dir = tempfile::tempdir().unwrap();
    let straight = dir.path().join("straight");
    bench(&straight, &["--trials", "5"]).success();
    assert_eq!(records(&straight).len(), 5);

    // kill -9 once the first record is on disk, while the others still run.
    let killed = dir.path().join("killed");
    let mut child = std::process::Command::new(assert_cmd::cargo::cargo_bin("mtgrasp"))
        .args(RUN)
        .args(["--trials", "5", "--out"])
        .arg(&killed)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let trials = killed.join("trials.jsonl");
    loop {
        let lines = std::fs::read_to_string(&trials).map_or(0, |t| t.lines().count());
        if lines >= 1 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before a record was seen"
        );
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no record after 2 min"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !killed.join("table.md").exists(),
        "the run finished before the kill"
    );
    let kept = records(&killed);
    assert!(!kept.is_empty() && kept.len() < 5, "{} records", kept.len());
    // A last line cut short by the kill is dropped too.
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&trials)
        .unwrap();
    std::io::Write::write_all(&mut f, b"{\"id\":\"ss-2-0").unwrap();
    drop(f);

    // Without --resume the folder is refused, naming the run file.
    bench(&killed, &["--trials", "5"])
        .failure()
        .stderr(predicate::str::contains("sim-bench.json"))
        .stderr(predicate::str::contains("--resume"));
    // Another configuration is refused, naming the difference.
    bench(&killed, &["--trials", "5", "--resume", "--max-moves", "9"])
        .failure()
        .stderr(predicate::str::contains("max moves 10 (now 9)"));
    bench(&killed, &["--trials", "1", "--resume"])
        .failure()
        .stderr(predicate::str::contains("trials 5 (now 1)"));
    bench(&killed, &["--trials", "5", "--resume"]).success();
    assert_eq!(records(&killed), records(&straight));
    assert_eq!(table(&killed), table(&straight));
    let text = std::fs::read_to_string(&trials).unwrap();
    assert_eq!(text.lines().count(), 5);
    // Resuming a finished run runs nothing and writes the same.
    bench(&killed, &["--trials", "5", "--resume"]).success();
    assert_eq!(std::fs::read_to_string(&trials).unwrap(), text);
}

/// A finished run is never replaced by a smaller one, nor an unrelated folder written
/// into; `--force` starts over.
#[test]
fn other_runs_and_other_files_are_never_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    bench(&run, &["--trials", "2"]).success();
    let before = std::fs::read(run.join("trials.jsonl")).unwrap();
    bench(&run, &["--trials", "1"])
        .failure()
        .stderr(predicate::str::contains("earlier `mtgrasp sim-bench` run"));
    assert_eq!(std::fs::read(run.join("trials.jsonl")).unwrap(), before);
    bench(&run, &["--trials", "1", "--force"]).success();
    assert_eq!(records(&run).len(), 1);

    let other = dir.path().join("notes");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("todo.txt"), b"mine").unwrap();
    bench(&other, &["--trials", "1"])
        .failure()
        .stderr(predicate::str::contains("holds no `mtgrasp sim-bench` run"));
    bench(&other, &["--trials", "1", "--resume"])
        .failure()
        .stderr(predicate::str::contains("no sim-bench.json"));
    assert_eq!(std::fs::read_dir(&other).unwrap().count(), 1);

    let file = dir.path().join("file.txt");
    std::fs::write(&file, b"x").unwrap();
    bench(&file, &["--trials", "1"])
        .failure()
        .stderr(predicate::str::contains("--out must be a folder"))
        .stderr(predicate::str::contains("os error").not());
}

#[test]
fn flag_ranges_are_the_real_ones() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let fails = |extra: &[&str], message: &str| {
        mtgrasp()
            .args(["sim-bench", "--trials", "1", "--out"])
            .arg(&out)
            .args(extra)
            .assert()
            .failure()
            .stderr(predicate::str::contains(message.to_string()));
    };
    fails(&["--max-moves", "4294967296"], "1..=100");
    fails(&["--max-moves", "0"], "1..=100");
    fails(&["--threads", "0"], "1..=256");
    fails(&["--threads", "100000"], "1..=256");
    assert!(!out.exists());
}

/// Without --weights, the model perceptions use the built-in pile model, as predict does,
/// and say so on stderr (stdout stays the JSON answer).
#[test]
fn the_model_perception_defaults_to_the_built_in_pile_model() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("model");
    let a = mtgrasp()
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
            "2",
            "--size",
            "160x120",
            "--quiet",
            "--json",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success()
        .stderr(predicate::str::contains(
            "no --weights: the built-in model models/vmrd-sim",
        ));
    let v: serde_json::Value = serde_json::from_slice(&a.get_output().stdout).unwrap();
    assert_eq!(v["model"]["ss"]["2"]["trials"], 1, "{v}");
}
