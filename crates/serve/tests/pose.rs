//! `POST /v1/pose` through the real server: the ground-truth grasps of simulated piles,
//! drawn into the image as the labels are and sent with the rendered depth (a 16-bit
//! millimetre PNG, as a RealSense gives it), the intrinsics and the camera's pose, come
//! back as robot-frame positions within 5 mm of the simulator's 3-D grasps; and the
//! endpoint's bad input.

mod common;
use common::*;

use base64::Engine;
use mtgrasp_data::image_io::{DepthImage, encode_depth_png_mm};
use mtgrasp_serve::{Limits, PoseResponse};
use mtgrasp_sim::{PileConfig, PileKind, generate_pile};
use serde_json::json;

#[test]
fn ground_truth_grasps_of_a_simulated_pile_come_back_within_5_mm() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, c) = serve_tiny(dir.path(), Limits::default());
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    let (mut checked, mut worst) = (0, 0.0f64);
    for (kind, index) in [(PileKind::Cluttered, 0), (PileKind::Stacking, 1)] {
        let cfg = PileConfig {
            kind,
            objects: (3, 4),
            ..PileConfig::default()
        };
        let pile = generate_pile(&cfg, 11, index).unwrap();
        let cam = pile.state.camera().unwrap();
        let (k, to_world) = mtgrasp_sim::camera::camera_frames(&cam);
        let depth = DepthImage::from_vec(
            cam.intrinsics.width,
            cam.intrinsics.height,
            pile.frame.depth.clone(),
        )
        .unwrap();
        let jaw = cfg.grasps.gripper.jaw_size;
        let mut sent = Vec::new();
        let mut corners = Vec::new();
        for g in pile.state.positive_grasps() {
            if g.kind == mtgrasp_sim::grasp::GraspKind::Pinch {
                continue; // a pinch's centre is at the sheet's edge, not over it
            }
            if let Some(c4) = g.image_corners(&cam, jaw) {
                corners.push(c4.map(|p| [p.x, p.y]));
                sent.push(g.centre);
            }
        }
        let body = json!({
            "depth": b64(&encode_depth_png_mm(&depth).unwrap()),
            "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
            "camera_to_robot": to_world,
            "gripper_width_mm": 100.0,
            "grasps": corners,
        });
        let r = c
            .post("/v1/pose", "application/json", body.to_string().as_bytes())
            .unwrap();
        assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
        check_schema(
            &openapi(&c),
            &json!({"$ref": "#/components/schemas/PoseResponse"}),
            &r.json().unwrap(),
            "",
        );
        let a: PoseResponse = serde_json::from_slice(&r.body).unwrap();
        assert_eq!(a.poses.len(), sent.len());
        for (ans, centre) in a.poses.iter().zip(&sent) {
            let Some(pose) = &ans.pose else { continue };
            let p = pose.robot.as_ref().unwrap().position;
            let d = ((p[0] - f64::from(centre[0])).powi(2) + (p[1] - f64::from(centre[1])).powi(2))
                .sqrt();
            worst = worst.max(d);
            assert!(d < 0.005, "{:.1} mm off in the table plane", d * 1e3);
            assert!(ans.fits_gripper.is_some());
            checked += 1;
        }
    }
    assert!(
        checked >= 5,
        "only {checked} grasps checked (worst {worst})"
    );
}

#[test]
fn pose_requests_with_bad_fields_are_400_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, c) = serve_tiny(dir.path(), Limits::default());
    let depth = base64::engine::general_purpose::STANDARD.encode(flat_depth(40, 30, 0.5));
    let rect = json!([[10, 10], [20, 10], [20, 15], [10, 15]]);
    let ok = json!({"depth": depth, "fx": 50, "fy": 50, "cx": 20, "cy": 15, "grasps": [rect]});
    let r = c
        .post("/v1/pose", "application/json", ok.to_string().as_bytes())
        .unwrap();
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let a: PoseResponse = serde_json::from_slice(&r.body).unwrap();
    let cam = a.poses[0].pose.as_ref().unwrap().camera.position;
    assert!((cam[2] - 0.5).abs() < 1e-3, "{cam:?}");
    let cases = [
        (
            json!({"fx": 50, "fy": 50, "cx": 20, "cy": 15, "grasps": [rect]}),
            "depth",
        ),
        (json!({"depth": depth, "grasps": [rect]}), "fx"),
        (
            json!({"depth": depth, "fx": 50, "fy": 50, "cx": 20, "cy": 15}),
            "grasps",
        ),
        (
            json!({"depth": depth, "fx": 50, "fy": 50, "cx": 20, "cy": 15, "grasps": [[[1, 2]]]}),
            "grasps",
        ),
        (
            json!({"depth": depth, "fx": 50, "fy": 50, "cx": 20, "cy": 15, "grasps": [rect], "target": "cup"}),
            "target",
        ),
        (
            json!({"depth": depth, "fx": 50, "fy": 50, "cx": 20, "cy": 15, "grasps": [rect], "image": depth}),
            "image",
        ),
        (
            json!({"depth": depth, "fx": -1, "fy": 50, "cx": 20, "cy": 15, "grasps": [rect]}),
            "fx",
        ),
    ];
    for (body, field) in cases {
        let r = c
            .post("/v1/pose", "application/json", body.to_string().as_bytes())
            .unwrap();
        assert_eq!(
            r.status,
            400,
            "{body}: {}",
            String::from_utf8_lossy(&r.body)
        );
        let v = r.json().unwrap();
        assert_eq!(v["error"]["field"], field, "{v}");
    }
    let many: Vec<_> = (0..1001).map(|_| rect.clone()).collect();
    let body = json!({"depth": depth, "fx": 50, "fy": 50, "cx": 20, "cy": 15, "grasps": many});
    let r = c
        .post("/v1/pose", "application/json", body.to_string().as_bytes())
        .unwrap();
    assert_eq!(r.status, 400);
    let r = c.post("/v1/pose", "text/plain", b"{}").unwrap();
    assert_eq!(r.status, 415);
}
