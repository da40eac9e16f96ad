//! `mtgrasp ros2` on the wire against an independent DDS peer: Cyclone DDS (PyPI
//! `cyclonedds`, the DDS under ROS 2's rmw_cyclonedds_cpp), driven by `ros2_peer.py`,
//! whose IDL spells out the ROS 2 wire conventions (`rt/` topics,
//! `sensor_msgs::msg::dds_::Image_` type names, plain CDR).
//!
//! The peer publishes a real VMRD photo (bgr8, with a flat 16UC1 depth) and a Cornell
//! image (rgb8, with its 32FC1 depth) with their CameraInfo, changes the target on the
//! target topic, and sends bad frames between the good ones (a wrong encoding, data of the
//! wrong length, a depth of another size, NaN intrinsics). The node must publish the
//! PoseArray, the PoseStamped and the JSON for each good frame, that JSON must equal what
//! `POST /v1/detect` answers for the same inputs (timings aside), each bad frame must give
//! a log line naming its problem and no answer, and SIGTERM must stop the node cleanly.
//!
//! **Network safety:** the node and the peer run inside a network namespace of their own
//! (`unshare --net`) whose only interface is `lo`, both configured for loopback too (the
//! node with `--interface 127.0.0.1`, Cyclone DDS with `lo` as its one interface). A
//! machine where the namespace cannot be made fails the test; it never falls back to the
//! machine's interfaces. The peer itself refuses to run when it sees another interface.
//!
//! `.ci/run` installs the peer (`pip install cyclonedds` in a virtual environment) and
//! points `MTGRASP_CYCLONEDDS_PYTHON` at its Python; missing, the test is skipped, and
//! fails under CI. `MTGRASP_ROS2_NODE_BIN` runs another `mtgrasp` binary (the release
//! build, for the README's latency) and `MTGRASP_ROS2_LATENCY_FRAMES` sets how many
//! repeats of the VMRD frame are timed (default 3).

mod util;

use base64::Engine;
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::encode_depth_png_mm;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The Python with `cyclonedds`, or `None` (skipped; a failure under CI).
fn peer_python() -> Option<PathBuf> {
    let py = std::env::var_os("MTGRASP_CYCLONEDDS_PYTHON")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("python3"));
    let ok = Command::new(&py)
        .args(["-c", "import cyclonedds"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(py)
    } else {
        mtgrasp_testutil::unavailable(&format!(
            "the Cyclone DDS peer: {} cannot import cyclonedds (set MTGRASP_CYCLONEDDS_PYTHON to a Python with `pip install cyclonedds`; .ci/run makes one)",
            py.display()
        ))
    }
}

/// `unshare --net` (with a user namespace when not root), checked to work: the test fails
/// here rather than run DDS on the machine's interfaces.
fn netns_prefix() -> Vec<String> {
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let mut cmd = vec!["unshare".to_string(), "--net".to_string()];
    if !root {
        cmd.push("--map-root-user".into());
    }
    let probe = Command::new(&cmd[0])
        .args(&cmd[1..])
        .args([
            "sh",
            "-c",
            // the namespace's own interfaces (/sys/class/net would show the host's: sysfs is
            // the mounting namespace's)
            "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && awk -F: 'NR > 2 { gsub(/ /, \"\", $1); print $1 }' /proc/self/net/dev",
        ])
        .output();
    match probe {
        Ok(o) if o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == "lo" => cmd,
        Ok(o) => panic!(
            "cannot make a network namespace with lo alone for the DDS test ({}): {}{}; this test never runs DDS on the machine's interfaces",
            cmd.join(" "),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!(
            "cannot run {} for the DDS test's network namespace: {e}; this test never runs DDS on the machine's interfaces",
            cmd[0]
        ),
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.display().to_string()
}

fn image_spec(file: String, w: u32, h: u32, bpp: u32, encoding: &str, stamp: [u32; 2]) -> Value {
    json!({"file": file, "width": w, "height": h, "step": w * bpp, "encoding": encoding, "stamp": stamp})
}

fn k(fx: f64, cx: f64, cy: f64) -> [f64; 9] {
    [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0]
}

/// A frame the node must answer, and how to ask `POST /v1/detect` the same.
struct Good {
    id: String,
    image_file: Vec<u8>,
    depth_file: Vec<u8>,
    k: [f64; 9],
    target: &'static str,
}

const CAMERA_TO_ROBOT: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.3],
    [0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 1.0],
    [0.0, 0.0, 0.0, 1.0],
];

fn without_timings(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("timings_ms");
    v
}

#[test]
fn ros2_node_answers_a_cyclone_dds_peer_like_post_detect() {
    let Some(vmrd) = util::real_data("vmrd-photos") else {
        return;
    };
    let Some(cornell) = util::real_data("cornell") else {
        return;
    };
    let Some(py) = peer_python() else { return };
    let netns = netns_prefix();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lim = mtgrasp_api::ImageLimits::default();

    // The VMRD photo as bgr8, decoded as `serve` decodes it, with a flat 16UC1 depth.
    let jpg = std::fs::read(vmrd.join("01121.jpg")).unwrap();
    let (rgb, _) = mtgrasp_api::decode::colour(&jpg, lim.max_image_side, lim.max_pixels).unwrap();
    let (w, h) = rgb.dimensions();
    let bgr: Vec<u8> = rgb
        .as_raw()
        .chunks_exact(3)
        .flat_map(|p| [p[2], p[1], p[0]])
        .collect();
    let flat = DepthImage::filled(w, h, 0.6);
    let mm: Vec<u8> = flat
        .to_millimetres()
        .unwrap()
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let vmrd_bgr = write(d, "vmrd.bgr", &bgr);
    let vmrd_mm = write(d, "vmrd.mm", &mm);
    let vmrd_k = k(
        0.9 * f64::from(w),
        f64::from(w - 1) / 2.0,
        f64::from(h - 1) / 2.0,
    );
    // The Cornell image as rgb8 with its own depth as 32FC1 metres.
    let png = std::fs::read(cornell.join("pcd0100r.png")).unwrap();
    let tiff = std::fs::read(cornell.join("pcd0100d.tiff")).unwrap();
    let (crgb, _) = mtgrasp_api::decode::colour(&png, lim.max_image_side, lim.max_pixels).unwrap();
    let cdepth =
        mtgrasp_api::decode::depth(&tiff, None, lim.max_image_side, lim.max_pixels).unwrap();
    let (cw, ch) = crgb.dimensions();
    let cornell_rgb = write(d, "cornell.rgb", crgb.as_raw());
    let f32le: Vec<u8> = cdepth.data.iter().flat_map(|v| v.to_le_bytes()).collect();
    let cornell_m = write(d, "cornell.f32", &f32le);
    let cornell_k = k(585.0, 319.5, 239.5);
    // Bad inputs.
    let short = write(d, "short.rgb", &crgb.as_raw()[..crgb.as_raw().len() - 3]);
    let half: Vec<u8> = DepthImage::filled(w / 2, h / 2, 0.6)
        .to_millimetres()
        .unwrap()
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let half = write(d, "half.mm", &half);

    let topics = json!({
        "color": "/cam/color/image_raw", "depth": "/cam/aligned_depth/image_raw",
        "camera_info": "/cam/color/camera_info", "target": "/mtgrasp/target",
        "grasps": "/mtgrasp/grasps", "next_pick": "/mtgrasp/next_pick",
        "detections": "/mtgrasp/detections",
    });
    let params = format!(
        "mtgrasp:\n  ros__parameters:\n    target: box\n    frame_id: base_link\n    camera_to_robot: {}\n    gripper_width_mm: 85\n    topics:\n      color: {}\n      depth: {}\n      camera_info: {}\n",
        serde_json::to_string(&CAMERA_TO_ROBOT).unwrap(),
        topics["color"].as_str().unwrap(),
        topics["depth"].as_str().unwrap(),
        topics["camera_info"].as_str().unwrap(),
    );
    let params_file = write(d, "params.yaml", params.as_bytes());

    let repeats: u32 = std::env::var("MTGRASP_ROS2_LATENCY_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3)
        .max(1);
    let mut steps = vec![json!({"kind": "info", "width": w, "height": h, "k": vmrd_k})];
    let mut good = Vec::new();
    let vmrd_png_depth = encode_depth_png_mm(&flat).unwrap();
    for i in 0..repeats {
        let stamp = [100 + i, 5_000_000];
        steps.push(json!({"kind": "frame", "expect": "answer",
            "colour": image_spec(vmrd_bgr.clone(), w, h, 3, "bgr8", stamp),
            "depth": image_spec(vmrd_mm.clone(), w, h, 2, "16UC1", stamp)}));
        good.push(Good {
            id: format!("{}.{:09}", stamp[0], stamp[1]),
            image_file: jpg.clone(),
            depth_file: vmrd_png_depth.clone(),
            k: vmrd_k,
            target: "box",
        });
    }
    let bad = |stamp: [u32; 2], colour: Value, depth: Value| {
        json!({"kind": "frame", "expect": "drop", "wait_s": 1.5, "colour": colour, "depth": depth})
            .as_object()
            .map(|o| {
                let mut o = o.clone();
                o["colour"]["stamp"] = json!(stamp);
                o["depth"]["stamp"] = json!(stamp);
                Value::Object(o)
            })
            .unwrap()
    };
    let vm_depth = image_spec(vmrd_mm.clone(), w, h, 2, "16UC1", [0, 0]);
    steps.push(bad(
        [200, 0],
        image_spec(vmrd_bgr.clone(), w, h, 3, "yuv422", [0, 0]),
        vm_depth.clone(),
    ));
    steps.push(bad(
        [201, 0],
        image_spec(short.clone(), cw, ch, 3, "rgb8", [0, 0]),
        image_spec(cornell_m.clone(), cw, ch, 4, "32FC1", [0, 0]),
    ));
    steps.push(bad(
        [202, 0],
        image_spec(vmrd_bgr.clone(), w, h, 3, "bgr8", [0, 0]),
        image_spec(half, w / 2, h / 2, 2, "16UC1", [0, 0]),
    ));
    // NaN intrinsics (JSON has none: the peer puts the NaN in)
    steps.push(json!({"kind": "info", "width": w, "height": h, "k": vmrd_k, "nan_fx": true}));
    steps.push(bad(
        [203, 0],
        image_spec(vmrd_bgr.clone(), w, h, 3, "bgr8", [0, 0]),
        vm_depth,
    ));
    // A new target on the topic, the Cornell calibration, the Cornell frame.
    steps.push(json!({"kind": "target", "data": "notebook"}));
    steps.push(json!({"kind": "info", "width": cw, "height": ch, "k": cornell_k}));
    let stamp = [300, 250_000_000];
    steps.push(json!({"kind": "frame", "expect": "answer",
        "colour": image_spec(cornell_rgb, cw, ch, 3, "rgb8", stamp),
        "depth": image_spec(cornell_m, cw, ch, 4, "32FC1", stamp)}));
    good.push(Good {
        id: "300.250000000".into(),
        image_file: png.clone(),
        depth_file: tiff.clone(),
        k: cornell_k,
        target: "notebook",
    });

    let node_bin = std::env::var_os("MTGRASP_ROS2_NODE_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| assert_cmd::cargo::cargo_bin("mtgrasp"));
    let node_log = d.join("node.log");
    let out_file = d.join("out.json");
    let manifest = json!({
        "node": [node_bin.display().to_string(), "ros2", "--params", params_file, "--interface", "127.0.0.1", "--domain-id", "0"],
        "node_log": node_log.display().to_string(),
        "out": out_file.display().to_string(),
        "topics": topics,
        "steps": steps,
    });
    let manifest_file = write(d, "manifest.json", manifest.to_string().as_bytes());
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2_peer.py");
    let script = format!(
        "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo && exec '{}' '{}' '{}'",
        py.display(),
        peer.display(),
        manifest_file
    );
    let mut child = Command::new(&netns[0])
        .args(&netns[1..])
        .args(["sh", "-c", &script])
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(600) {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "the peer ran over 600 s; node log:\n{}",
                std::fs::read_to_string(&node_log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let log = std::fs::read_to_string(&node_log).unwrap_or_default();
    assert!(
        status.success(),
        "the peer failed ({status}); node log:\n{log}"
    );
    let out: Value = serde_json::from_slice(&std::fs::read(&out_file).unwrap()).unwrap();
    assert_eq!(out["errors"], json!([]), "node log:\n{log}");
    assert_eq!(
        out["node_exit"], 0,
        "the node did not stop cleanly on SIGTERM:\n{log}"
    );
    assert!(log.contains("stopping: leaving the DDS domain"), "{log}");

    // Each bad frame: a log line naming its problem, no answer; the next good frame answered.
    for (id, words) in [
        ("200.000000000", "\"yuv422\""),
        ("201.000000000", "needs"),
        ("202.000000000", "the depth image is"),
        ("203.000000000", "fx"),
    ] {
        let line = log
            .lines()
            .find(|l| l.contains(&format!("frame {id} dropped")))
            .unwrap_or_else(|| panic!("no log line for bad frame {id}:\n{log}"));
        assert!(line.contains(words), "{line}");
        assert!(out["answers"].get(id).is_none(), "bad frame {id} answered");
    }

    // The JSON equals `POST /v1/detect`'s answer for the same inputs; the poses are its poses.
    let weights = mtgrasp_infer::BuiltinModel::VmrdSim.weights().unwrap();
    let server = mtgrasp_serve::start(mtgrasp_serve::ServeConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        ..mtgrasp_serve::ServeConfig::new(weights)
    })
    .unwrap();
    let client = mtgrasp_serve::Client::new(server.addr());
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    for g in &good {
        let node = out["answers"]
            .get(&g.id)
            .unwrap_or_else(|| panic!("no answer to frame {}:\n{log}", g.id))
            .clone();
        let body = json!({
            "image": b64(&g.image_file), "depth": b64(&g.depth_file),
            "fx": g.k[0], "fy": g.k[4], "cx": g.k[2], "cy": g.k[5],
            "camera_to_robot": CAMERA_TO_ROBOT, "target": g.target,
            "gripper_width_mm": 85, "image_id": g.id,
        });
        let r = client
            .post(
                "/v1/detect",
                "application/json",
                body.to_string().as_bytes(),
            )
            .unwrap();
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let http = r.json().unwrap();
        assert_eq!(
            without_timings(node.clone()),
            without_timings(http),
            "frame {}",
            g.id
        );
        assert!(
            node["plan"]["target"].to_string().contains(g.target),
            "frame {}: plan {}",
            g.id,
            node["plan"]
        );
        let poses = &out["poses"][&g.id];
        assert_eq!(poses["frame_id"], "base_link");
        let want: Vec<Value> = node["objects"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|o| o["pose"]["robot"].as_object())
            .map(|r| json!([r["position"], r["orientation"]]))
            .collect();
        assert_eq!(poses["poses"], json!(want), "frame {}", g.id);
        let first = node["plan"]["steps"][0]["object"].as_u64();
        let first_pose =
            first.and_then(|i| node["objects"][i as usize]["pose"]["robot"].as_object());
        match first_pose {
            Some(r) => assert_eq!(
                out["next_picks"][&g.id]["pose"],
                json!([r["position"], r["orientation"]]),
                "frame {}",
                g.id
            ),
            None => assert!(out["next_picks"].get(&g.id).is_none()),
        }
    }
    server.shutdown().unwrap();

    let mut lat: Vec<f64> = good[..repeats as usize]
        .iter()
        .filter_map(|g| out["latency_ms"][&g.id].as_f64())
        .collect();
    lat.sort_by(f64::total_cmp);
    let _ = std::io::Write::write_all(
        &mut std::io::stderr(),
        format!(
            "image publication -> PoseArray arrival, VMRD {w}x{h} frame, {} frames: median {:.1} ms, min {:.1}, max {:.1} (all {lat:?}); discovery {} s\n",
            lat.len(),
            lat[lat.len() / 2],
            lat[0],
            lat[lat.len() - 1],
            out["discovered_s"]
        )
        .as_bytes(),
    );
}
