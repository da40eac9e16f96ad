//! The real server on a free loopback port, spoken to over HTTP: the happy path on the
//! VMRD photos and a Cornell sample with depth, the frames of the metric poses, every bad
//! input, the bounded queue, the timeout and graceful shutdown.

mod common;
use common::*;

use mtgrasp_geometry::camera::Intrinsics;
use mtgrasp_scene::Target;
use mtgrasp_serve::client::multipart;
use mtgrasp_serve::{DetectRequest, Limits};
use serde_json::{Value, json};
use std::time::Duration;

const K: Intrinsics = Intrinsics {
    fx: 615.0,
    fy: 610.0,
    cx: 319.5,
    cy: 239.5,
};

/// Camera 1 m above the robot base looking straight down, 0.3 m along robot x.
const T: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.3],
    [0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 1.0],
    [0.0, 0.0, 0.0, 1.0],
];

#[test]
fn vmrd_photos_json_and_multipart_answer_the_documented_schema() {
    let Some(photos) = mtgrasp_testutil::real_data("vmrd-photos") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let doc = openapi(&c);
    let mut n = 0;
    for e in std::fs::read_dir(&photos).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "jpg") {
            continue;
        }
        let bytes = std::fs::read(&p).unwrap();
        let mut req = DetectRequest::new(&bytes);
        req.target = Some(Target::Class("cup".into()));
        req.min_score = Some(0.0);
        req.image_id = Some(p.file_stem().unwrap().to_string_lossy().into_owned());
        let body = serde_json::to_vec(&req).unwrap();
        let r = c.post("/v1/detect", "application/json", &body).unwrap();
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let v = r.json().unwrap();
        check_detect_answer(&doc, 200, &v);
        let a: mtgrasp_serve::DetectResponse = serde_json::from_value(v).unwrap();
        assert_eq!(a.image, req.image_id.clone().unwrap());
        assert!(
            !a.objects.is_empty(),
            "a random network with thresholds 0 finds objects"
        );
        assert!(a.plan.is_some());
        assert!(
            a.objects.iter().all(|o| o.pose.is_none()),
            "no depth: no poses"
        );
        assert!(a.timings_ms.network > 0.0 && a.timings_ms.total >= a.timings_ms.network);
        let img = image::load_from_memory(&bytes).unwrap();
        assert_eq!((a.width, a.height), (img.width(), img.height()));
        n += 1;
        if n == 1 {
            // The same photo as a multipart form answers the same scene.
            let (ct, form) = multipart(&[
                ("image", Some("photo.jpg"), &bytes),
                ("target", None, b"cup"),
                ("min_score", None, b"0"),
                ("image_id", None, a.image.as_bytes()),
            ]);
            let m: mtgrasp_serve::DetectResponse =
                serde_json::from_slice(&c.post("/v1/detect", &ct, &form).unwrap().body).unwrap();
            assert_eq!(m.objects, a.objects);
            assert_eq!(m.plan, a.plan);
        }
    }
    assert!(n >= 4, "{n} photos");
    let metrics = String::from_utf8(c.get("/metrics").unwrap().body).unwrap();
    assert!(
        metrics.contains("mtgrasp_http_requests_total{route=\"/v1/detect\",status=\"200\"} 5"),
        "{metrics}"
    );
    assert!(metrics.contains(
        "mtgrasp_http_request_duration_seconds_bucket{route=\"/v1/detect\",le=\"+Inf\"} 5"
    ));
    server.shutdown().unwrap();
}

/// Checks every pose of an answer against the frames of `geometry::camera`: the
/// position projects back to the grasp's centre, the closing axis runs along the
/// rectangle's p0 -> p1 edge, the approach is the optical axis, and the robot-frame pose
/// is the camera-frame one moved by `T`.
fn check_frames(a: &mtgrasp_serve::DetectResponse, k: &Intrinsics, depth_m: f64) -> usize {
    let mut posed = 0;
    for o in &a.objects {
        let (Some(g), Some(pose)) = (&o.object.grasp, &o.pose) else {
            continue;
        };
        posed += 1;
        let c = g.corners;
        let (u, v) = k.project(pose.camera.position);
        let (cu, cv) = ((c[0][0] + c[2][0]) / 2.0, (c[0][1] + c[2][1]) / 2.0);
        assert!(
            (u - cu).abs() < 1e-6 && (v - cv).abs() < 1e-6,
            "{u},{v} vs {cu},{cv}"
        );
        assert!((pose.camera.position[2] - depth_m).abs() < 2e-3);
        assert_eq!(pose.camera.approach, [0.0, 0.0, 1.0]);
        let (dx, dy) = (c[1][0] - c[0][0], c[1][1] - c[0][1]);
        let ax = pose.camera.closing_axis;
        // Parallel (either sign) to the opening edge, scaled per axis by the focal lengths.
        let (ex, ey) = (dx / k.fx, dy / k.fy);
        let cross = ax[0] * ey - ax[1] * ex;
        assert!(
            cross.abs() < 1e-6 * ex.hypot(ey).max(1e-9),
            "{ax:?} vs {ex},{ey}"
        );
        // The opening in metres at that depth.
        assert!((pose.opening_m - ex.hypot(ey) * depth_m).abs() < 2e-3 * (1.0 + pose.opening_m));
        let r = pose.robot.as_ref().expect("transform given: robot pose");
        let p = pose.camera.position;
        let want = [
            T[0][0] * p[0] + T[0][1] * p[1] + T[0][2] * p[2] + T[0][3],
            T[1][0] * p[0] + T[1][1] * p[1] + T[1][2] * p[2] + T[1][3],
            T[2][0] * p[0] + T[2][1] * p[1] + T[2][2] * p[2] + T[2][3],
        ];
        for (got, want) in r.position.iter().zip(want) {
            assert!((got - want).abs() < 1e-9);
        }
        assert!(
            (r.approach[2] + 1.0).abs() < 1e-9,
            "looking down: approach is robot -z"
        );
        assert!((r.yaw + pose.camera.yaw).abs() < 1e-9 || (r.yaw + pose.camera.yaw).abs() > 3.1);
    }
    posed
}

#[test]
fn poses_follow_the_documented_frames_with_depth_scale() {
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let doc = openapi(&c);
    let colour = image(640, 480, false);
    // 0.7 m stored as 7000 units of 0.1 mm: depth_scale 1e-4 m per unit. The PNG holds
    // millimetres, so a flat 0.7 m image written as millimetres holds 700; ask for it as 7000
    // by writing 7.0 "metres" and scaling by 0.1.
    let depth = flat_depth(640, 480, 7.0);
    let mut req = DetectRequest::new(&colour)
        .with_depth(&depth)
        .with_intrinsics(&K);
    req.depth_scale = Some(1e-4);
    req.camera_to_robot = Some(T);
    req.min_score = Some(0.0);
    req.gripper_width_mm = Some(85.0);
    let r = c
        .post(
            "/v1/detect",
            "application/json",
            &serde_json::to_vec(&req).unwrap(),
        )
        .unwrap();
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    check_detect_answer(&doc, 200, &r.json().unwrap());
    let a: mtgrasp_serve::DetectResponse = serde_json::from_slice(&r.body).unwrap();
    let posed = check_frames(&a, &K, 0.7);
    assert!(posed > 0, "some objects have paired grasps and poses");
    assert!(
        a.objects
            .iter()
            .filter(|o| o.pose.is_some())
            .all(|o| o.fits_gripper == Some(o.pose.unwrap().opening_m * 1000.0 <= 85.0))
    );
    server.shutdown().unwrap();
}

#[test]
fn cornell_sample_with_float_tiff_depth_gets_metric_poses() {
    let Some(cornell) = mtgrasp_testutil::real_data("cornell") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let colour = std::fs::read(cornell.join("pcd0100r.png")).unwrap();
    let depth = std::fs::read(cornell.join("pcd0100d.tiff")).unwrap();
    let k = Intrinsics {
        fx: 585.6,
        fy: 585.6,
        cx: 319.5,
        cy: 239.5,
    };
    // Multipart, as curl sends it, with the transform as JSON text.
    let t = serde_json::to_string(&T).unwrap();
    let (ct, form) = multipart(&[
        ("image", Some("pcd0100r.png"), &colour),
        ("depth", Some("pcd0100d.tiff"), &depth),
        ("fx", None, b"585.6"),
        ("fy", None, b"585.6"),
        ("cx", None, b"319.5"),
        ("cy", None, b"239.5"),
        ("camera_to_robot", None, t.as_bytes()),
        ("min_score", None, b"0"),
    ]);
    let r = c.post("/v1/detect", &ct, &form).unwrap();
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let a: mtgrasp_serve::DetectResponse = serde_json::from_slice(&r.body).unwrap();
    let mut posed = 0;
    for o in &a.objects {
        if let Some(p) = &o.pose {
            posed += 1;
            // Cornell's depth images hold 0.3-3 m (table, floor beyond it).
            assert!(
                p.camera.position[2] > 0.2 && p.camera.position[2] < 3.0,
                "{p:?}"
            );
            assert!(p.robot.is_some());
            let (u, v) = k.project(p.camera.position);
            let g = o.object.grasp.as_ref().unwrap().corners;
            assert!((u - (g[0][0] + g[2][0]) / 2.0).abs() < 1e-6);
            assert!((v - (g[0][1] + g[2][1]) / 2.0).abs() < 1e-6);
        } else if o.object.grasp.is_some() {
            assert!(o.pose_error.is_some(), "a grasp without a pose says why");
        }
    }
    assert!(posed > 0);
    server.shutdown().unwrap();
}

fn post_json(c: &mtgrasp_serve::Client, v: &Value) -> (u16, Value) {
    let r = c
        .post(
            "/v1/detect",
            "application/json",
            &serde_json::to_vec(v).unwrap(),
        )
        .unwrap();
    (r.status, r.json().unwrap_or(Value::Null))
}

#[test]
fn every_bad_input_is_a_4xx_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_body_bytes: 256 << 10,
        max_image_side: 1024,
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let doc = openapi(&c);
    let b64 = |b: &[u8]| {
        use base64::Engine;
        base64::engine::general_purpose::STANDARD.encode(b)
    };
    let png = b64(&image(64, 48, false));
    let bomb = png_claiming(100_000, 100_000);
    let mut truncated = image(64, 48, false);
    truncated.truncate(60);
    let grey8 = {
        let mut out = Vec::new();
        image::GrayImage::new(64, 48)
            .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
            .unwrap();
        out
    };
    let cases: Vec<(Value, u16, &str)> = vec![
        (json!({}), 400, "image"),
        (json!({"image": 3}), 400, "image"),
        (json!({"image": "***"}), 400, "image"),
        (json!({"image": b64(b"hello, not an image")}), 400, "image"),
        (json!({"image": b64(&truncated)}), 400, "image"),
        (json!({"image": b64(&bomb)}), 413, "image"),
        (json!({"image": b64(&image(1100, 8, false))}), 413, "image"),
        (json!({"image": png, "colour": 1}), 400, "colour"),
        (
            json!({"image": png, "fx": 600, "fy": 600, "cx": 320}),
            400,
            "cy",
        ),
        (
            json!({"image": png, "fx": -1, "fy": 600, "cx": 320, "cy": 240}),
            400,
            "fx",
        ),
        (
            json!({"image": png, "fx": "a lot", "fy": 600, "cx": 320, "cy": 240}),
            400,
            "fx",
        ),
        (
            json!({"image": png, "camera_to_robot": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}),
            400,
            "camera_to_robot",
        ),
        (
            json!({"image": png, "camera_to_robot": [1, 2, 3]}),
            400,
            "camera_to_robot",
        ),
        (
            json!({"image": png, "depth": b64(&flat_depth(32, 32, 0.5))}),
            400,
            "depth",
        ),
        (json!({"image": png, "depth": b64(&grey8)}), 400, "depth"),
        (json!({"image": png, "depth": png}), 400, "depth"),
        (json!({"image": png, "depth_scale": 0}), 400, "depth_scale"),
        (json!({"image": png, "target": "unicorn"}), 400, "target"),
        (json!({"image": png, "target": -1}), 400, "target"),
        (json!({"image": png, "target": ""}), 400, "target"),
        (json!({"image": png, "min_score": 1.5}), 400, "min_score"),
        (
            json!({"image": png, "last_seen": [5, 5, 1, 1]}),
            400,
            "last_seen",
        ),
        (
            json!({"image": png, "gripper_width_mm": -3}),
            400,
            "gripper_width_mm",
        ),
        (json!([1, 2]), 400, "body"),
    ];
    for (body, status, field) in &cases {
        let (s, v) = post_json(&c, body);
        assert_eq!(s, *status, "{body:.80}: {v}");
        assert_eq!(v["error"]["field"], *field, "{v}");
        assert!(
            v["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty())
        );
        check_detect_answer(&doc, s, &v);
    }
    // Raw bodies: not JSON, a wrong content type, too large, a broken multipart form.
    let raw: Vec<(&str, Vec<u8>, u16)> = vec![
        ("application/json", b"{\"image\": ".to_vec(), 400),
        ("text/plain", b"hello".to_vec(), 415),
        ("application/json", vec![b' '; 300 << 10], 413),
        (
            "multipart/form-data; boundary=xyz",
            b"--xyz\r\nbroken".to_vec(),
            400,
        ),
        ("multipart/form-data", b"no boundary".to_vec(), 400),
    ];
    for (ct, body, status) in raw {
        let r = c.post("/v1/detect", ct, &body).unwrap();
        assert_eq!(
            r.status,
            status,
            "{ct}: {}",
            String::from_utf8_lossy(&r.body)
        );
        let v = r.json().unwrap();
        assert_eq!(v["error"]["field"], "body", "{v}");
    }
    let (ct, form) = multipart(&[
        ("image", Some("a.png"), &image(64, 48, false)),
        ("fx", None, b"abc"),
    ]);
    let r = c.post("/v1/detect", &ct, &form).unwrap();
    assert_eq!(
        (r.status, r.json().unwrap()["error"]["field"].clone()),
        (400, json!("fx"))
    );
    // Unknown routes and methods answer JSON too.
    let r = c.get("/v2/nothing").unwrap();
    assert_eq!(r.status, 404);
    assert!(r.json().unwrap()["error"]["message"].is_string());
    let r = c.get("/v1/detect").unwrap();
    assert_eq!(r.status, 405);
    assert!(r.json().unwrap()["error"]["message"].is_string());
    // And the server is still well.
    assert_eq!(
        c.get("/healthz").unwrap().json().unwrap(),
        json!({"status": "ok"})
    );
    let (s, _) = post_json(&c, &json!({"image": png}));
    assert_eq!(s, 200);
    server.shutdown().unwrap();
}

#[test]
fn a_full_queue_answers_503_with_retry_after_and_others_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_queue: 1,
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let body = serde_json::to_vec(&DetectRequest::new(&image(640, 480, false))).unwrap();
    let mut seen_503 = false;
    for _round in 0..5 {
        let barrier = std::sync::Arc::new(std::sync::Barrier::new(12));
        let handles: Vec<_> = (0..12)
            .map(|_| {
                let (c, b, body) = (c.clone(), barrier.clone(), body.clone());
                std::thread::spawn(move || {
                    b.wait();
                    c.post("/v1/detect", "application/json", &body).unwrap()
                })
            })
            .collect();
        for h in handles {
            let r = h.join().unwrap();
            match r.status {
                200 => {}
                503 => {
                    seen_503 = true;
                    assert_eq!(r.header("retry-after"), Some("1"));
                    assert!(r.json().unwrap()["error"]["message"].is_string());
                }
                s => panic!("status {s}: {}", String::from_utf8_lossy(&r.body)),
            }
        }
        if seen_503 {
            break;
        }
    }
    assert!(seen_503, "12 simultaneous requests against a queue of 1");
    let m = String::from_utf8(c.get("/metrics").unwrap().body).unwrap();
    assert!(!m.contains("mtgrasp_queue_rejected_total 0"), "{m}");
    server.shutdown().unwrap();
}

#[test]
fn a_slow_request_times_out_with_504_and_shutdown_finishes_requests_in_flight() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        timeout: Duration::from_micros(1),
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let b64 = {
        use base64::Engine;
        base64::engine::general_purpose::STANDARD.encode(image(640, 480, false))
    };
    let (s, v) = post_json(&c, &json!({ "image": b64 }));
    assert_eq!(s, 504, "{v}");
    server.shutdown().unwrap();

    // Graceful shutdown: requests sent before it are answered.
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let body = serde_json::to_vec(&DetectRequest::new(&image(640, 480, false))).unwrap();
    let handles: Vec<_> = (0..3)
        .map(|_| {
            let (c, body) = (c.clone(), body.clone());
            std::thread::spawn(move || c.post("/v1/detect", "application/json", &body))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(30));
    let addr = server.addr();
    server.shutdown().unwrap();
    for h in handles {
        let r = h.join().unwrap().unwrap();
        assert_eq!(r.status, 200);
    }
    assert!(std::net::TcpStream::connect(addr).is_err(), "stopped");
}

#[test]
fn model_health_metrics_viewer_and_openapi_describe_every_route() {
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let doc = openapi(&c);
    assert_eq!(doc["openapi"], "3.0.3");
    let paths = doc["paths"].as_object().unwrap();
    let mut described: Vec<(String, String)> = paths
        .iter()
        .flat_map(|(p, ops)| {
            ops.as_object()
                .unwrap()
                .keys()
                .map(move |m| (m.clone(), p.clone()))
        })
        .collect();
    described.sort();
    let mut routes: Vec<(String, String)> = mtgrasp_serve::openapi::ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    routes.sort();
    assert_eq!(described, routes);
    for (m, p) in &routes {
        if m == "get" {
            let r = c.get(p).unwrap();
            assert_eq!(r.status, 200, "{p}");
            let schema = &doc["paths"][p]["get"]["responses"]["200"]["content"];
            let (ct, s) = schema.as_object().unwrap().iter().next().unwrap();
            assert!(
                r.header("content-type").unwrap().starts_with(ct.as_str()),
                "{p}"
            );
            if ct == "application/json" {
                check_schema(
                    &doc,
                    s["schema"].as_object().map(|_| &s["schema"]).unwrap(),
                    &r.json().unwrap(),
                    p,
                );
            }
        }
    }
    let m = c.model().unwrap();
    assert_eq!(m.classes.len(), 31);
    assert_eq!(m.input_size, 64);
    assert_eq!(m.backend, "flex");
    let page = String::from_utf8(c.get("/").unwrap().body).unwrap();
    assert!(page.contains("<canvas") && page.contains("v1/detect"));
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "no CDN"
    );
    server.shutdown().unwrap();
}

/// A request without `min_score` is answered at the gates of the weights' calibration
/// (`calibration.toml` beside them); one with `min_score` at that score; weights without a
/// calibration at 0.25.
#[test]
fn a_request_without_min_score_gets_the_calibrated_gate() {
    let dir = tempfile::tempdir().unwrap();
    let answer_gate = |c: &mtgrasp_serve::Client, min_score: Option<f32>| {
        let mut req = DetectRequest::new(&image(96, 64, false));
        req.min_score = min_score;
        let body = serde_json::to_vec(&req).unwrap();
        let r = c.post("/v1/detect", "application/json", &body).unwrap();
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        let a: mtgrasp_serve::DetectResponse = serde_json::from_value(r.json().unwrap()).unwrap();
        a.min_score
    };
    {
        let (_s, c) = serve_tiny(dir.path(), Limits::default());
        assert_eq!(answer_gate(&c, None), 0.25);
    }
    std::fs::write(
        dir.path().join("calibration.toml"),
        "relation_score_threshold = 0.4\nmin_score = 0.35\ngrasp_min_score = 0.01\n",
    )
    .unwrap();
    let (_s, c) = serve_tiny(dir.path(), Limits::default());
    assert_eq!(answer_gate(&c, None), 0.35);
    assert_eq!(answer_gate(&c, Some(0.1)), 0.1);
}
