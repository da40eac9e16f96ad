//! `examples/client.py` (Python, standard library only) against a live server.

mod common;
use common::*;

use mtgrasp_serve::Limits;
use std::path::Path;
use std::process::Command;

#[test]
fn the_python_client_gets_poses_in_the_robot_frame() {
    let Some(python) =
        mtgrasp_testutil::external_tool("MTGRASP_PYTHON", &["python3"], "apt-get install python3")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (server, _c) = serve_tiny(dir.path(), Limits::default());
    let img = dir.path().join("pile.png");
    std::fs::write(&img, image(320, 240, false)).unwrap();
    let depth = dir.path().join("pile_depth.png");
    std::fs::write(&depth, flat_depth(320, 240, 0.6)).unwrap();
    let pose = dir.path().join("camera_pose.txt");
    std::fs::write(&pose, "1 0 0 0.3\n0 -1 0 0\n0 0 -1 1\n0 0 0 1\n").unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/client.py");
    let run = |extra: &[&str]| {
        Command::new(&python)
            .arg(&script)
            .args(["--url", &server.url(), "--image"])
            .arg(&img)
            .arg("--depth")
            .arg(&depth)
            .arg("--camera-pose")
            .arg(&pose)
            .args(["--intrinsics", "300,300,159.5,119.5", "--min-score", "0"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&["--target", "cup", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let objects = v["objects"].as_array().unwrap();
    assert!(!objects.is_empty());
    let posed: Vec<_> = objects.iter().filter(|o| !o["pose"].is_null()).collect();
    assert!(!posed.is_empty());
    for o in posed {
        // 0.6 m below a camera 1 m above the base: z = 0.4 in the robot frame.
        let z = o["pose"]["robot"]["position"][2].as_f64().unwrap();
        assert!((z - 0.4).abs() < 2e-3, "{z}");
    }
    assert!(v["plan"]["target"] == "cup");
    // The summary, and an error answer becomes a message and exit status 1.
    let out = run(&[]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("objects"));
    let out = run(&["--target", "unicorn"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("400") && err.contains("target"), "{err}");
    server.shutdown().unwrap();
}
