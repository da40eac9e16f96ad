//! The node's parameters file (`--params FILE.yaml`), in the layout of a ROS 2 parameters
//! file: the parameters under `<node name>: ros__parameters:` (or `/**:`), or the mapping
//! of parameters alone. Every key is optional; an unknown key is refused, naming it.
//!
//! ```yaml
//! mtgrasp:
//!   ros__parameters:
//!     target: cup                  # class name or object index; changed at run time on topics.target
//!     frame_id: base_link          # frame of the published poses (with camera_to_robot)
//!     camera_to_robot:             # the camera's pose in the robot base frame:
//!       translation: [0.3, 0.0, 1.0]          #   translation + quaternion [x, y, z, w],
//!       rotation: [1.0, 0.0, 0.0, 0.0]        #   or 16 numbers row-major (camera_pose.txt)
//!     min_score: 0.25              # left out: the network's calibrated gates
//!     gripper_width_mm: 85
//!     depth_offset_m: 0.0
//!     depth_range_m: [0.05, 10.0]
//!     sync_slop_s: 0.02            # colour/depth stamps further apart do not pair
//!     sync_queue: 8
//!     max_image_side: 4096
//!     max_pixels: 16777216
//!     topics:
//!       color: /camera/camera/color/image_raw
//!       depth: /camera/camera/aligned_depth_to_color/image_raw   # "" = colour only
//!       camera_info: /camera/camera/color/camera_info
//!       target: /mtgrasp/target
//!       grasps: /mtgrasp/grasps
//!       next_pick: /mtgrasp/next_pick
//!       detections: /mtgrasp/detections
//! ```

use crate::pairing::{DEFAULT_QUEUE, DEFAULT_SLOP_S};
use glam::{DMat4, DQuat, DVec3};
use mtgrasp_api::ImageLimits;
use mtgrasp_geometry::camera::{
    DEFAULT_DEPTH_RANGE_M, Transform4, check_depth_range, check_transform,
};
use mtgrasp_scene::Target;
use serde::Deserialize;
use std::path::Path;

/// The topics, remappable in the parameters file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Topics {
    /// Colour `sensor_msgs/msg/Image` (rgb8 or bgr8), subscribed.
    pub color: String,
    /// Depth `sensor_msgs/msg/Image` (16UC1 mm or 32FC1 m) of the colour image's size,
    /// subscribed; empty: colour only, no poses.
    pub depth: String,
    /// `sensor_msgs/msg/CameraInfo` of the colour camera, subscribed.
    pub camera_info: String,
    /// `std_msgs/msg/String`: a new target (class name or object index; empty clears it).
    pub target: String,
    /// `geometry_msgs/msg/PoseArray` of the paired grasps, published.
    pub grasps: String,
    /// `geometry_msgs/msg/PoseStamped` of the plan's next pick, published.
    pub next_pick: String,
    /// `std_msgs/msg/String`: the JSON answer of `POST /v1/detect`, published.
    pub detections: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            color: "/camera/camera/color/image_raw".into(),
            depth: "/camera/camera/aligned_depth_to_color/image_raw".into(),
            camera_info: "/camera/camera/color/camera_info".into(),
            target: "/mtgrasp/target".into(),
            grasps: "/mtgrasp/grasps".into(),
            next_pick: "/mtgrasp/next_pick".into(),
            detections: "/mtgrasp/detections".into(),
        }
    }
}

/// A target as the file gives it: a name or an index.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
enum TargetParam {
    Index(u64),
    Name(String),
}

/// The camera's pose as the file gives it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
enum PoseParam {
    Rows(Vec<Vec<f64>>),
    Flat(Vec<f64>),
    TranslationRotation {
        translation: [f64; 3],
        rotation: [f64; 4],
    },
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    target: Option<TargetParam>,
    frame_id: Option<String>,
    camera_to_robot: Option<PoseParam>,
    min_score: Option<f32>,
    gripper_width_mm: Option<f64>,
    depth_offset_m: Option<f64>,
    depth_range_m: Option<[f64; 2]>,
    sync_slop_s: Option<f64>,
    sync_queue: Option<usize>,
    max_image_side: Option<u32>,
    max_pixels: Option<u64>,
    #[serde(default)]
    topics: Topics,
}

/// The node's parameters, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// The pick target at start.
    pub target: Option<Target>,
    /// Frame of the published poses when `camera_to_robot` is given (else the image's
    /// frame). Default `base_link`.
    pub frame_id: String,
    /// The camera's pose in the robot base frame, checked rigid.
    pub camera_to_robot: Option<Transform4>,
    /// Objects and grasps scoring above it are answered. Default (`None`): the network's
    /// calibrated gates (`calibration.toml` beside its weights), else 0.25.
    pub min_score: Option<f32>,
    /// The gripper's maximum opening, millimetres.
    pub gripper_width_mm: Option<f64>,
    /// Metres past the surface the finger tips close. Default 0.
    pub depth_offset_m: f64,
    /// The depth sensor's range, metres. Default `[0.05, 10]`.
    pub depth_range_m: [f64; 2],
    /// Largest stamp difference of a colour/depth pair, seconds. Default 0.02.
    pub sync_slop_s: f64,
    /// Messages of each stream waiting for their pair, at most. Default 8.
    pub sync_queue: usize,
    /// Frames over these are dropped (as `serve` answers 413).
    pub limits: ImageLimits,
    /// The topics.
    pub topics: Topics,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            target: None,
            frame_id: "base_link".into(),
            camera_to_robot: None,
            min_score: None,
            gripper_width_mm: None,
            depth_offset_m: 0.0,
            depth_range_m: [DEFAULT_DEPTH_RANGE_M.0, DEFAULT_DEPTH_RANGE_M.1],
            sync_slop_s: DEFAULT_SLOP_S,
            sync_queue: DEFAULT_QUEUE,
            limits: ImageLimits::default(),
            topics: Topics::default(),
        }
    }
}

/// A 4x4 from translation + quaternion `[x, y, z, w]` (normalised; its norm must be
/// within 1 % of 1).
fn from_translation_rotation(t: [f64; 3], q: [f64; 4]) -> Result<Transform4, String> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(n.is_finite() && (0.99..=1.01).contains(&n)) {
        return Err(format!(
            "camera_to_robot: rotation must be a unit quaternion [x, y, z, w], its norm is {n}"
        ));
    }
    let rotation = DQuat::from_array(q.map(|v| v / n));
    // glam is column-major; a Transform4 holds rows.
    Ok(DMat4::from_rotation_translation(rotation, DVec3::from(t))
        .transpose()
        .to_cols_array_2d())
}

fn transform(p: PoseParam) -> Result<Transform4, String> {
    let flat: Vec<f64> = match p {
        PoseParam::TranslationRotation {
            translation,
            rotation,
        } => return from_translation_rotation(translation, rotation),
        PoseParam::Flat(v) => v,
        PoseParam::Rows(rows) => {
            if rows.len() != 4 || rows.iter().any(|r| r.len() != 4) {
                return Err("camera_to_robot: a 4x4 must have 4 rows of 4 numbers".into());
            }
            rows.concat()
        }
    };
    if flat.len() != 16 {
        return Err(format!(
            "camera_to_robot: 16 numbers (a 4x4 row-major) expected, got {}",
            flat.len()
        ));
    }
    let mut t = [[0.0; 4]; 4];
    for (i, v) in flat.into_iter().enumerate() {
        t[i / 4][i % 4] = v;
    }
    Ok(t)
}

impl Params {
    /// Reads and checks a parameters file.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses and checks a parameters file's text.
    pub fn parse(text: &str) -> Result<Self, String> {
        let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
        let v = match v {
            serde_yaml_ng::Value::Null => serde_yaml_ng::Value::Mapping(Default::default()),
            v => v,
        };
        // `node: {ros__parameters: {...}}` (one node), or the parameters alone
        let inner = match &v {
            serde_yaml_ng::Value::Mapping(m) if m.len() == 1 => m
                .values()
                .next()
                .and_then(|n| n.get("ros__parameters"))
                .cloned(),
            _ => None,
        };
        let f: File = serde_yaml_ng::from_value(inner.unwrap_or(v)).map_err(|e| e.to_string())?;
        let d = Self::default();
        let target = match f.target {
            None => None,
            Some(TargetParam::Index(i)) => Some(Target::Index(
                usize::try_from(i).map_err(|_| "target: index too large".to_string())?,
            )),
            Some(TargetParam::Name(s)) if s.trim().is_empty() => None,
            Some(TargetParam::Name(s)) => Some(s.parse::<Target>()?),
        };
        let camera_to_robot = match f.camera_to_robot {
            None => None,
            Some(p) => {
                let t = transform(p)?;
                check_transform(&t).map_err(|e| format!("{}: {}", e.field, e.message))?;
                Some(t)
            }
        };
        let min_score = f.min_score.or(d.min_score);
        if let Some(m) = min_score
            && !(0.0..=1.0).contains(&m)
        {
            return Err("min_score must be in [0, 1]".into());
        }
        if let Some(g) = f.gripper_width_mm
            && !(g.is_finite() && g > 0.0)
        {
            return Err("gripper_width_mm must be positive".into());
        }
        let depth_offset_m = f.depth_offset_m.unwrap_or(0.0);
        if depth_offset_m.is_nan() || depth_offset_m.abs() > 10.0 {
            return Err("depth_offset_m must be within [-10, 10] metres".into());
        }
        let depth_range_m = f.depth_range_m.unwrap_or(d.depth_range_m);
        check_depth_range(depth_range_m[0], depth_range_m[1])
            .map_err(|e| format!("{}: {}", e.field, e.message))?;
        let sync_slop_s = f.sync_slop_s.unwrap_or(d.sync_slop_s);
        if !(sync_slop_s.is_finite() && sync_slop_s > 0.0 && sync_slop_s <= 1.0) {
            return Err("sync_slop_s must be in (0, 1] seconds".into());
        }
        let sync_queue = f.sync_queue.unwrap_or(d.sync_queue);
        if !(1..=64).contains(&sync_queue) {
            return Err("sync_queue must be in 1..=64".into());
        }
        let limits = ImageLimits {
            max_image_side: f.max_image_side.unwrap_or(d.limits.max_image_side),
            max_pixels: f.max_pixels.unwrap_or(d.limits.max_pixels),
        };
        if limits.max_image_side == 0 || limits.max_pixels == 0 {
            return Err("max_image_side and max_pixels must be positive".into());
        }
        let frame_id = f.frame_id.unwrap_or(d.frame_id);
        if frame_id.len() > 256 {
            return Err("frame_id: at most 256 bytes".into());
        }
        for (name, t) in [
            ("color", &f.topics.color),
            ("camera_info", &f.topics.camera_info),
            ("target", &f.topics.target),
            ("grasps", &f.topics.grasps),
            ("next_pick", &f.topics.next_pick),
            ("detections", &f.topics.detections),
        ] {
            if t.is_empty() {
                return Err(format!("topics.{name} must not be empty"));
            }
        }
        Ok(Self {
            target,
            frame_id,
            camera_to_robot,
            min_score,
            gripper_width_mm: f.gripper_width_mm,
            depth_offset_m,
            depth_range_m,
            sync_slop_s,
            sync_queue,
            limits,
            topics: f.topics,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_layout_and_bare_layout_parse() {
        let p = Params::parse(
            "mtgrasp:\n  ros__parameters:\n    target: cup\n    camera_to_robot:\n      translation: [0.3, 0, 1]\n      rotation: [1, 0, 0, 0]\n    topics:\n      depth: /d\n",
        )
        .unwrap();
        assert_eq!(p.target, Some(Target::Class("cup".into())));
        let t = p.camera_to_robot.unwrap();
        assert_eq!(t[0], [1.0, 0.0, 0.0, 0.3]);
        assert_eq!(t[1], [0.0, -1.0, 0.0, 0.0]);
        assert_eq!(t[2], [0.0, 0.0, -1.0, 1.0]);
        assert_eq!(p.topics.depth, "/d");
        assert_eq!(p.topics.color, Topics::default().color);
        let p = Params::parse("target: 2\ncamera_to_robot: [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n")
            .unwrap();
        assert_eq!(p.target, Some(Target::Index(2)));
        assert_eq!(Params::parse("").unwrap(), Params::default());
    }

    #[test]
    fn bad_parameters_are_refused_naming_them() {
        for (text, word) in [
            ("colour_topic: /x\n", "colour_topic"),
            ("min_score: 2\n", "min_score"),
            (
                "camera_to_robot: [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n",
                "camera_to_robot",
            ),
            (
                "camera_to_robot: {translation: [0,0,0], rotation: [0,0,0,0]}\n",
                "camera_to_robot",
            ),
            ("camera_to_robot: [1, 2]\n", "camera_to_robot"),
            ("depth_range_m: [0, 1]\n", "depth_range_m"),
            ("sync_slop_s: 0\n", "sync_slop_s"),
            ("topics: {colr: /x}\n", "colr"),
            ("topics: {grasps: ''}\n", "grasps"),
        ] {
            let e = Params::parse(text).unwrap_err();
            assert!(e.contains(word), "{text}: {e}");
        }
    }
}
