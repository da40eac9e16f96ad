//! Issue #29, findings 5, 6 and 10 through the real server: broken images are refused
//! (decoded to their end), and no pose is answered that the camera could not have seen
//! (absurd but finite intrinsics, depth out of the sensor's range, a far or non-rigid
//! `camera_to_robot`, unknown `intrinsics` keys): each a 400 naming the field, or a
//! `pose_error`, never a number.

mod common;
use common::*;

use base64::Engine;
use mtgrasp_data::image_io::{DepthImage, encode_depth_tiff};
use mtgrasp_serve::{Limits, PoseResponse};
use serde_json::{Value, json};

fn b64(b: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(b)
}

fn post(c: &mtgrasp_serve::Client, path: &str, body: &Value) -> (u16, Value) {
    let r = c
        .post(path, "application/json", body.to_string().as_bytes())
        .unwrap();
    (r.status, r.json().unwrap_or(Value::Null))
}

#[test]
fn broken_images_are_400_naming_the_image() {
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let whole = mtgrasp_testutil::textured_jpeg(1040, 780, false);
    let (status, _) = post(&c, "/v1/detect", &json!({"image": b64(&whole)}));
    assert_eq!(status, 200);
    // Cut in half: it used to answer 200 with detections on the grey-filled rest.
    let half = &whole[..whole.len() / 2];
    let (status, v) = post(&c, "/v1/detect", &json!({"image": b64(half)}));
    assert_eq!(status, 400, "{v}");
    assert_eq!(v["error"]["field"], "image", "{v}");
    let m = v["error"]["message"].as_str().unwrap();
    assert!(m.contains("truncated JPEG"), "{m}");
    // A header claiming 4000 x 4000 over 1040 x 780 of data: it used to answer 200 at
    // 4000 x 4000.
    let mut big = whole.clone();
    let sof = big.windows(2).position(|m| m == [0xFF, 0xC0]).unwrap();
    big[sof + 5..sof + 7].copy_from_slice(&4000u16.to_be_bytes());
    big[sof + 7..sof + 9].copy_from_slice(&4000u16.to_be_bytes());
    let (status, v) = post(&c, "/v1/detect", &json!({"image": b64(&big)}));
    assert_eq!(status, 400, "{v}");
    assert_eq!(v["error"]["field"], "image", "{v}");
    let m = v["error"]["message"].as_str().unwrap();
    assert!(m.contains("claims 4000x4000"), "{m}");
    server.shutdown().unwrap();
}

#[test]
fn absurd_pose_inputs_are_400_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let png = b64(&image(640, 480, false));
    let depth = b64(&flat_depth(640, 480, 0.6));
    let base =
        json!({"image": png, "depth": depth, "fx": 615, "fy": 615, "cx": 319.5, "cy": 239.5});
    let (status, v) = post(&c, "/v1/detect", &base);
    assert_eq!(status, 200, "{v}");
    let with = |k: &str, x: Value| {
        let mut b = base.clone();
        b[k] = x;
        b
    };
    let far = json!([[1, 0, 0, 1.7e308], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]);
    let mirror = json!([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]);
    let cases = [
        (with("cx", json!(1e308)), "cx"),
        (with("cy", json!(-5000)), "cy"),
        (with("fx", json!(1e308)), "fx"),
        (with("fy", json!(0.5)), "fy"),
        (with("camera_to_robot", far), "camera_to_robot"),
        (with("camera_to_robot", mirror), "camera_to_robot"),
        (with("depth_range_m", json!([0.05, 1e30])), "depth_range_m"),
    ];
    for (body, field) in cases {
        let (status, v) = post(&c, "/v1/detect", &body);
        assert_eq!(status, 400, "{field}: {v}");
        assert_eq!(v["error"]["field"], field, "{v}");
        let m = v["error"]["message"].as_str().unwrap();
        assert!(!m.contains("no direction"), "{m}");
    }
    // Unknown keys in `intrinsics` are refused, naming the key.
    let body = json!({"image": png, "intrinsics": {"fx": 615, "fy": 615, "cx": 319.5, "cy": 239.5, "k1": 0.1}});
    let (status, v) = post(&c, "/v1/detect", &body);
    assert_eq!(status, 400, "{v}");
    assert_eq!(v["error"]["field"], "intrinsics", "{v}");
    assert!(
        v["error"]["message"].as_str().unwrap().contains("\"k1\""),
        "{v}"
    );
    server.shutdown().unwrap();
}

#[test]
fn depth_outside_the_sensor_range_gives_a_pose_error_not_a_pose() {
    let dir = tempfile::tempdir().unwrap();
    let (server, c) = serve_tiny(dir.path(), Limits::default());
    let rect = json!([[300, 230], [340, 230], [340, 250], [300, 250]]);
    let k = json!({"fx": 615, "fy": 615, "cx": 319.5, "cy": 239.5});
    let tiff = |d: f32| b64(&encode_depth_tiff(&DepthImage::filled(640, 480, d)).unwrap());
    let pose = |depth: String, extra: Value| -> PoseResponse {
        let mut body = json!({"depth": depth, "intrinsics": k, "grasps": [rect]});
        if let Value::Object(m) = extra {
            for (key, v) in m {
                body[key] = v;
            }
        }
        let (status, v) = post(&c, "/v1/pose", &body);
        assert_eq!(status, 200, "{v}");
        serde_json::from_value(v).unwrap()
    };
    // A depth of 1e30 m used to give a pose 1e30 m away.
    for d in [1e30, 25.0, 0.01] {
        let a = pose(tiff(d), json!({}));
        assert!(a.poses[0].pose.is_none(), "{d}: {:?}", a.poses[0]);
        let e = a.poses[0].pose_error.as_deref().unwrap();
        assert!(e.starts_with("depth:") && e.contains("range"), "{e}");
    }
    // A sensor that reads farther says so.
    let a = pose(tiff(25.0), json!({"depth_range_m": [0.5, 40]}));
    let p = a.poses[0].pose.as_ref().unwrap().camera.position;
    assert!((p[2] - 25.0).abs() < 1e-3, "{p:?}");
    // The intrinsics are checked against the depth image's size here.
    let mut body = json!({"depth": tiff(0.6), "fx": 615, "fy": 615, "cx": 1e308, "cy": 239.5, "grasps": [rect]});
    let (status, v) = post(&c, "/v1/pose", &body);
    assert_eq!(status, 400, "{v}");
    assert_eq!(v["error"]["field"], "cx", "{v}");
    body["cx"] = json!(319.5);
    body["camera_to_robot"] = json!([[1, 0, 0, 1.7e308], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]);
    let (status, v) = post(&c, "/v1/pose", &body);
    assert_eq!(status, 400, "{v}");
    assert_eq!(v["error"]["field"], "camera_to_robot", "{v}");
    server.shutdown().unwrap();
}
