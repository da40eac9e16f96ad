//! `mtgrasp sim-bench`: a tiny oracle run end to end, and clear errors on bad input.

mod util;

use predicates::str::contains;
use util::mtgrasp;

#[test]
fn a_tiny_oracle_run_writes_records_and_prints_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let args = [
        "sim-bench",
        "--perception",
        "oracle",
        "--tasks",
        "ss",
        "--objects",
        "2",
        "--trials",
        "1",
        "--size",
        "160x120",
        "--seed",
        "3",
        "--json",
        "--record",
        "ss-2-000",
        "--out",
    ];
    let a = mtgrasp().args(args).arg(&out).assert().success();
    let text = String::from_utf8(a.get_output().stdout.clone()).unwrap();
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    assert_eq!(v["oracle"]["ss"]["2"]["trials"], 1, "{v}");
    let lines = std::fs::read_to_string(out.join("trials.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 1);
    let rec = out.join("trials").join("ss-2-000").join("oracle");
    assert!(rec.join("step-00.png").is_file() && rec.join("step-00.world.json").is_file());
    // The same seed gives the same table (in a folder of its own: a finished run is not
    // written over).
    let b = mtgrasp()
        .args(args)
        .arg(dir.path().join("again"))
        .assert()
        .success();
    assert_eq!(b.get_output().stdout, a.get_output().stdout);
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| {
        mtgrasp()
            .args(["sim-bench", "--out"])
            .arg(dir.path())
            .args(extra)
            .assert()
            .failure()
    };
    run(&["--trials", "0"]).stderr(contains("trials per cell"));
    run(&["--trials", "99999999"]).stderr(contains("trials per cell"));
    run(&["--tasks", "cs,xs"]).stderr(contains("unknown task"));
    run(&["--objects", "5-2"]).stderr(contains("MIN <= MAX"));
    run(&["--objects", "7-9"]).stderr(contains("none of the tasks"));
    run(&["--perception", "model", "--weights", "/nonexistent/run"]).stderr(contains("weights"));
    run(&["--perception", "magic"]).stderr(contains("unknown perception"));
    run(&["--record", "cs-9-000"]).stderr(contains("not a trial"));
}

/// `--export-frames`: every step's frame and labels as a VMRD data set that `data check`
/// accepts, the piles after removals among them; the trials are those of a run without
/// it.
#[test]
fn exported_frames_are_a_checked_data_set_of_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "sim-bench",
        "--perception",
        "oracle",
        "--tasks",
        "is",
        "--objects",
        "3",
        "--trials",
        "2",
        "--size",
        "160x120",
        "--seed",
        "3",
        "--json",
        "--out",
    ];
    let frames = dir.path().join("frames");
    let a = mtgrasp()
        .args(args)
        .arg(dir.path().join("with"))
        .arg("--export-frames")
        .arg(&frames)
        .assert()
        .success();
    let b = mtgrasp()
        .args(args)
        .arg(dir.path().join("without"))
        .assert()
        .success();
    assert_eq!(a.get_output().stdout, b.get_output().stdout);
    mtgrasp()
        .args(["data", "check"])
        .arg(&frames)
        .assert()
        .success();
    let ids = std::fs::read_to_string(frames.join("ImageSets/Main/trainval.txt")).unwrap();
    let ids: Vec<&str> = ids.lines().collect();
    let trials = std::fs::read_to_string(dir.path().join("with/trials.jsonl")).unwrap();
    let steps: usize = trials
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["steps"].as_array().unwrap().len()
        })
        .sum();
    assert_eq!(ids.len(), steps, "{ids:?}");
    assert!(ids.contains(&"is-3-000-oracle-00"), "{ids:?}");
    // A later step of a trial shows fewer objects than its first.
    let later = ids
        .iter()
        .find(|id| id.ends_with("-01"))
        .expect("a trial with a second step");
    let first = later.replace("-01", "-00");
    let count = |id: &str| {
        let xml = std::fs::read_to_string(frames.join(format!("Annotations/{id}.xml"))).unwrap();
        xml.matches("<object>").count()
    };
    assert!(count(later) < count(&first), "{later} vs {first}");
    assert!(frames.join(format!("JPEGImages/{later}.jpg")).is_file());
    // Never into a folder that holds files, never with --resume.
    mtgrasp()
        .args(args)
        .arg(dir.path().join("again"))
        .arg("--export-frames")
        .arg(&frames)
        .assert()
        .failure()
        .stderr(predicates::str::contains("holds files"));
    mtgrasp()
        .args(args)
        .arg(dir.path().join("with"))
        .args(["--resume", "--export-frames"])
        .arg(dir.path().join("new"))
        .assert()
        .failure()
        .stderr(predicates::str::contains("--resume"));
}
