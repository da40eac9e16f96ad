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
