//! The answer for one frame, built from the network's [`Scene`]: the confident view, the
//! pick plan, each paired grasp's metric pose. `POST /v1/detect` answers it as JSON and the
//! ROS 2 node publishes the same JSON and the poses as messages.

use crate::error::{ApiError, quote};
use crate::request::{DetectResponse, DetectedObject, Parsed, TimingsMs};
use mtgrasp_data::DepthImage;
use mtgrasp_geometry::BBox;
use mtgrasp_geometry::camera::{DepthView, grasp_pose};
use mtgrasp_scene::{ConfidentView, Scene, Target, plan_pick};
use std::time::Duration;

/// A class target must name one of the network's classes (case-insensitive, trimmed): an
/// error naming `target` and listing the classes otherwise. Checked before the network
/// runs.
pub fn check_target_class(target: Option<&Target>, classes: &[String]) -> Result<(), ApiError> {
    if let Some(Target::Class(c)) = target {
        let c = c.trim().to_lowercase();
        if !classes.iter().any(|k| k.to_lowercase() == c) {
            return Err(ApiError::field(
                "target",
                format!(
                    "unknown class {}; the network knows: {}",
                    quote(&c),
                    classes.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// Milliseconds, rounded to the microsecond, as `timings_ms` holds them.
pub fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e6).round() / 1e3
}

/// The gates a front door answers with when a request leaves `min_score` out: the
/// network's (`Predictor::gates`: its calibration's, else the default).
pub use mtgrasp_scene::Gates;

/// The answer for one frame: the confident view at `gates` (the request's `min_score`
/// when it gives one), the plan, the poses (`batch_size` 1 and zero timings, for the
/// caller to fill in).
pub fn answer(
    p: &Parsed,
    scene: &Scene,
    depth: Option<&DepthImage>,
    width: u32,
    height: u32,
    mut notes: Vec<String>,
    gates: Gates,
) -> Result<DetectResponse, ApiError> {
    let g = gates.with_min_score(p.min_score);
    let view = ConfidentView::with_gates(scene, g.objects, g.grasps)
        .map_err(|e| ApiError::field("min_score", e.to_string()))?;
    let record = view.scene.to_record(&p.image_id);
    let plan = match &p.target {
        None => None,
        Some(t) => {
            let last = p.last_seen.map(|[a, b, c, d]| BBox::new(a, b, c, d));
            Some(
                plan_pick(&view.scene, &p.image_id, t, last.as_ref())
                    .map_err(|e| ApiError::field("target", e.to_string()))?,
            )
        }
    };
    let depth_cfg = p.depth_config();
    let posing = match (depth, &p.intrinsics) {
        (Some(d), Some(k)) => Some((d, k)),
        (Some(_), None) => {
            notes.push("no poses: depth given without the intrinsics fx, fy, cx, cy".into());
            None
        }
        (None, Some(_)) => {
            notes.push("no poses: intrinsics given without a depth image".into());
            None
        }
        (None, None) => None,
    };
    if p.camera_to_robot.is_some() && posing.is_none() {
        notes.push("camera_to_robot unused: robot-frame poses need depth and intrinsics".into());
    }
    let objects = record
        .objects
        .iter()
        .zip(&view.scene.objects)
        .enumerate()
        .map(|(index, (object, so))| {
            let (mut pose, mut pose_error) = (None, None);
            if let (Some((d, k)), Some(g)) = (posing, &so.grasp) {
                let dv = DepthView {
                    width: d.width as usize,
                    height: d.height as usize,
                    data: &d.data,
                };
                match g
                    .rect()
                    .and_then(|r| grasp_pose(&r, &dv, k, &depth_cfg, p.camera_to_robot.as_ref()))
                {
                    Ok(g) => pose = Some(g),
                    Err(e) => pose_error = Some(e.to_string()),
                }
            }
            let fits_gripper = match (&pose, p.gripper_width_mm) {
                (Some(g), Some(w)) => Some(g.opening_m * 1000.0 <= w),
                _ => None,
            };
            DetectedObject {
                index,
                object: object.clone(),
                pose,
                pose_error,
                fits_gripper,
            }
        })
        .collect();
    Ok(DetectResponse {
        image: p.image_id.clone(),
        width,
        height,
        min_score: g.objects,
        objects,
        relations: record.relations,
        grasps: record.grasps,
        plan,
        batch_size: 1,
        timings_ms: TimingsMs::default(),
        notes,
    })
}
