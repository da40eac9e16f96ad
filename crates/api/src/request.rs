//! The wire format of `POST /v1/detect` and `GET /v1/model` (the ROS 2 node publishes the
//! same answer): the request fields, how a
//! JSON body and a multipart form carry them, and the answer.
//!
//! # Request fields
//! | field | type | meaning |
//! |---|---|---|
//! | `image` | PNG or JPEG (base64 in JSON, a file part in multipart) | the colour image, required |
//! | `depth` | 16-bit grey PNG, or one-channel TIFF (float or 16-bit) | depth, same size as `image` |
//! | `depth_scale` | number > 0 | metres per depth unit; default 0.001 for 16-bit values (millimetres), 1 for float TIFF (metres) |
//! | `fx`, `fy`, `cx`, `cy` | numbers | pinhole intrinsics in pixels, all four or none (or `intrinsics`: an object with exactly these four keys); `fx`, `fy` within 0.1 to 20 times the image's larger side, the principal point within the image and a margin of half its size |
//! | `camera_to_robot` | 4x4 numbers (nested, or 16 row-major) | the camera's pose in the robot base frame: a rigid transform (orthonormal rotation, determinant +1), translation at most 100 m |
//! | `depth_range_m` | `[min, max]` metres, default `[0.05, 10]` | the depth sensor's range: a grasp whose depth lies outside gets a `pose_error` naming `depth`; within `[0.001, 100]` |
//! | `target` | class name, or object index of the answer | plan the picks that reach it |
//! | `last_seen` | `[xmin, ymin, xmax, ymax]` | the target's box in an earlier frame (invisible-target rule) |
//! | `min_score` | number in `[0, 1]`, default: the network's calibrated gates, else 0.25 | objects and grasps scoring above it are answered |
//! | `depth_offset_m` | number, default 0 | how far past the surface the finger tips close |
//! | `gripper_width_mm` | number > 0 | the gripper's maximum opening: each pose says whether it fits |
//! | `image_id` | string, default `"frame"` | echoed as `image` in the answer and the plan |
//!
//! In multipart every field is a part: `image` and `depth` file parts, the others text
//! (`camera_to_robot` as JSON text). Unknown fields are refused, naming them.
//!
//! No pose is answered that the camera could not have seen (the bounds of
//! `mtgrasp_geometry::camera`, "What may become a pose"): intrinsics out of a real camera's
//! range for the image's size, a non-rigid or far-away `camera_to_robot` and a bad
//! `depth_range_m` are 400s naming the field; a grasp whose depth lies outside the
//! sensor's range gets a `pose_error`, never a number.

use crate::error::ApiError;
use base64::Engine;
use mtgrasp_geometry::camera::{
    DEFAULT_DEPTH_RANGE_M, GraspDepthConfig, GraspPose, Intrinsics, OutOfBounds, Transform4,
};
use mtgrasp_scene::{PickPlan, PredGrasp, PredObject, PredRelation, Target};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// The request fields a client may send.
pub const FIELDS: [&str; 16] = [
    "image",
    "depth",
    "depth_scale",
    "fx",
    "fy",
    "cx",
    "cy",
    "camera_to_robot",
    "target",
    "last_seen",
    "min_score",
    "depth_offset_m",
    "gripper_width_mm",
    "image_id",
    "intrinsics",
    "depth_range_m",
];

/// A detection request as a client builds it (serialises to the JSON body, images in
/// base64).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectRequest {
    /// The colour image file's bytes, base64.
    pub image: String,
    /// The depth image file's bytes, base64.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<String>,
    /// Metres per depth unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_scale: Option<f64>,
    /// Focal length x, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fx: Option<f64>,
    /// Focal length y, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fy: Option<f64>,
    /// Principal point column, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f64>,
    /// Principal point row, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f64>,
    /// The camera's pose in the robot base frame, row-major.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_to_robot: Option<Transform4>,
    /// A class name or an object index.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<Target>,
    /// The target's box in an earlier frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_seen: Option<[f64; 4]>,
    /// Score threshold of the answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_score: Option<f32>,
    /// Metres past the surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_offset_m: Option<f64>,
    /// The gripper's maximum opening, millimetres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gripper_width_mm: Option<f64>,
    /// Echoed as the answer's `image`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_id: Option<String>,
    /// The depth sensor's range `[min, max]`, metres (default `[0.05, 10]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_range_m: Option<[f64; 2]>,
}

impl DetectRequest {
    /// A request for the image file `bytes` (PNG or JPEG).
    pub fn new(image: &[u8]) -> Self {
        Self {
            image: base64::engine::general_purpose::STANDARD.encode(image),
            ..Self::default()
        }
    }

    /// With a depth image file (16-bit PNG millimetres or TIFF).
    pub fn with_depth(mut self, depth: &[u8]) -> Self {
        self.depth = Some(base64::engine::general_purpose::STANDARD.encode(depth));
        self
    }

    /// With the camera intrinsics.
    pub fn with_intrinsics(mut self, k: &Intrinsics) -> Self {
        (self.fx, self.fy, self.cx, self.cy) = (Some(k.fx), Some(k.fy), Some(k.cx), Some(k.cy));
        self
    }
}

/// Milliseconds spent on each part of a request.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TimingsMs {
    /// Waiting for the network worker.
    pub queue: f64,
    /// Decoding the images and preparing the network input.
    pub preprocess: f64,
    /// The forward pass (of the whole batch this request was in).
    pub network: f64,
    /// Decoding, NMS, pairing, relations, planning and poses.
    pub postprocess: f64,
    /// From the body being read to the answer being ready.
    pub total: f64,
}

/// An object of the answer: the predictions record's object (SPEC §6) plus its index and
/// its paired grasp's metric pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectedObject {
    /// Index in the answer's `objects` (relations and the plan use it).
    pub index: usize,
    /// Box, class, score, paired grasp rectangle, CC (`children`) and FC (`parents`).
    #[serde(flatten)]
    pub object: PredObject,
    /// The paired grasp as a gripper pose, when the request had depth and intrinsics and
    /// the object has a paired grasp with valid depth under it.
    pub pose: Option<GraspPose>,
    /// Why there is no pose although depth and intrinsics were given.
    pub pose_error: Option<String>,
    /// Whether the grasp's opening fits `gripper_width_mm` (when both are known).
    pub fits_gripper: Option<bool>,
}

/// Most grasp rectangles one `POST /v1/pose` request may carry.
pub const MAX_POSE_GRASPS: usize = 1000;

/// One rectangle's answer of `POST /v1/pose`, in the order asked.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PoseAnswer {
    /// The metric pose (camera frame, and robot frame given `camera_to_robot`).
    pub pose: Option<GraspPose>,
    /// Why there is no pose (no valid depth under the rectangle, ...).
    pub pose_error: Option<String>,
    /// Whether the opening fits `gripper_width_mm`, when given.
    pub fits_gripper: Option<bool>,
}

/// The answer of `POST /v1/pose`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PoseResponse {
    /// One answer per rectangle, in the order asked.
    pub poses: Vec<PoseAnswer>,
    /// Notes (unused fields, ...).
    pub notes: Vec<String>,
}
/// The answer of `POST /v1/detect`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectResponse {
    /// The request's `image_id`.
    pub image: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The threshold used: objects and grasps scoring above it are listed.
    pub min_score: f32,
    /// The objects, best first.
    pub objects: Vec<DetectedObject>,
    /// "Lies on" relations between `objects` (`child` lies on `parent`).
    pub relations: Vec<PredRelation>,
    /// Every grasp above `min_score`, best first (paired or not).
    pub grasps: Vec<PredGrasp>,
    /// The pick plan for `target`, in the answer's object indices.
    pub plan: Option<PickPlan>,
    /// How many requests shared the forward pass.
    pub batch_size: usize,
    /// Where the time went.
    pub timings_ms: TimingsMs,
    /// Things worth knowing (alpha dropped, depth ignored by the network).
    pub notes: Vec<String>,
}

/// The answer of `GET /v1/model`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// The weights file served.
    pub weights: String,
    /// The forward pass: the burn device name (`flex`, `cuda`, `wgpu`), or `ort (ONNX
    /// Runtime, CPU)`.
    pub backend: String,
    /// Class names, in the network's order.
    pub classes: Vec<String>,
    /// Side of the square network input, pixels.
    pub input_size: usize,
    /// Input mode (`Rgb`, `Rgd`, `Rgbd`, ...).
    pub input_mode: String,
    /// Whether a depth image is required by the network itself.
    pub needs_depth: bool,
    /// Requests per forward pass, at most.
    pub max_batch: usize,
    /// The full network configuration.
    pub config: Value,
    /// The post-processing thresholds.
    pub postprocess: Value,
    /// The server's limits.
    pub limits: Value,
    /// mtgrasp version.
    pub version: String,
}

/// One field as received.
#[derive(Debug, Clone)]
pub enum Raw {
    /// A JSON value.
    Json(Value),
    /// A multipart text part.
    Text(String),
    /// A multipart file part.
    Bytes(Vec<u8>),
}

/// A request's fields by name, checked against [`FIELDS`].
#[derive(Debug, Default)]
pub struct RawFields(pub BTreeMap<String, Raw>);

/// A parsed request: every field checked on its own (the images are still files; their
/// sizes and the intrinsics against them are checked when they are decoded,
/// [`crate::decode::decode_frame`]). The ROS 2 node builds one from its parameters and
/// messages, with the images already decoded and `image` empty.
#[derive(Debug, Clone)]
pub struct Parsed {
    /// The colour image file's bytes.
    pub image: Vec<u8>,
    /// The depth image file's bytes.
    pub depth: Option<Vec<u8>>,
    /// Metres per stored depth unit, when given.
    pub depth_scale: Option<f64>,
    /// The pinhole intrinsics, when given.
    pub intrinsics: Option<Intrinsics>,
    /// The camera's pose in the robot base frame, checked rigid.
    pub camera_to_robot: Option<Transform4>,
    /// The pick target.
    pub target: Option<Target>,
    /// The target's box in an earlier frame.
    pub last_seen: Option<[f64; 4]>,
    /// Objects and grasps scoring above it are answered; `None` (left out): the network's
    /// calibrated gates ([`crate::answer::Gates`]), else [`DEFAULT_MIN_SCORE`].
    pub min_score: Option<f32>,
    /// Metres past the surface the finger tips close.
    pub depth_offset_m: f64,
    /// The gripper's maximum opening, millimetres.
    pub gripper_width_mm: Option<f64>,
    /// Echoed as the answer's `image`.
    pub image_id: String,
    /// The depth sensor's range `[min, max]`, metres.
    pub depth_range_m: [f64; 2],
}

impl Parsed {
    /// A request with every optional field left out (what an empty JSON body but for
    /// `image` parses to), for a front door that fills the fields itself.
    pub fn with_defaults(image_id: impl Into<String>) -> Self {
        Self {
            image: Vec::new(),
            depth: None,
            depth_scale: None,
            intrinsics: None,
            camera_to_robot: None,
            target: None,
            last_seen: None,
            min_score: None,
            depth_offset_m: 0.0,
            gripper_width_mm: None,
            image_id: image_id.into(),
            depth_range_m: [DEFAULT_DEPTH_RANGE_M.0, DEFAULT_DEPTH_RANGE_M.1],
        }
    }
}

/// `min_score` when a request leaves it out and the network has no calibration.
pub use mtgrasp_scene::DEFAULT_MIN_SCORE;

/// An out-of-bounds pose input as a 400 naming its field.
fn out_of_bounds(e: OutOfBounds) -> ApiError {
    ApiError::field(e.field, e.message)
}

impl Parsed {
    /// Checks the intrinsics (when given) against what a real camera of a `width x
    /// height` image has: an error naming `fx`, `fy`, `cx` or `cy` otherwise.
    pub fn check_intrinsics_for(&self, width: u32, height: u32) -> Result<(), ApiError> {
        match &self.intrinsics {
            Some(k) => k
                .check_for_image(width as usize, height as usize)
                .map_err(out_of_bounds),
            None => Ok(()),
        }
    }

    /// How the poses' depth is estimated: the defaults, with the request's
    /// `depth_offset_m` and `depth_range_m`.
    pub fn depth_config(&self) -> GraspDepthConfig {
        GraspDepthConfig {
            depth_offset_m: self.depth_offset_m,
            min_depth_m: self.depth_range_m[0],
            max_depth_m: self.depth_range_m[1],
            ..GraspDepthConfig::default()
        }
    }
}

impl RawFields {
    /// Adds a field; a second one of the same name, or an unknown name, is refused.
    pub fn insert(&mut self, name: &str, v: Raw) -> Result<(), ApiError> {
        if !FIELDS.contains(&name) {
            return Err(ApiError::field(
                name,
                format!(
                    "unknown field {}; known fields: {}",
                    crate::error::quote(name),
                    FIELDS.join(", ")
                ),
            ));
        }
        if self.0.insert(name.to_string(), v).is_some() {
            return Err(ApiError::field(name, "given twice"));
        }
        Ok(())
    }

    /// The fields of a JSON body (an object).
    pub fn from_json(body: &[u8]) -> Result<Self, ApiError> {
        let v: Value = serde_json::from_slice(body)
            .map_err(|e| ApiError::field("body", format!("not valid JSON: {e}")))?;
        let Value::Object(map) = v else {
            return Err(ApiError::field("body", "the JSON body must be an object"));
        };
        let mut out = Self::default();
        for (k, v) in map {
            if v.is_null() {
                if !FIELDS.contains(&k.as_str()) {
                    out.insert(&k, Raw::Json(v))?;
                }
                continue;
            }
            out.insert(&k, Raw::Json(v))?;
        }
        Ok(out)
    }

    fn get(&self, name: &str) -> Option<&Raw> {
        self.0.get(name)
    }

    fn bytes(&self, name: &str) -> Result<Option<Vec<u8>>, ApiError> {
        let Some(raw) = self.get(name) else {
            return Ok(None);
        };
        let b64 = match raw {
            Raw::Bytes(b) => return Ok(Some(b.clone())),
            Raw::Text(s) => s.as_str(),
            Raw::Json(Value::String(s)) => s.as_str(),
            Raw::Json(_) => {
                return Err(ApiError::field(
                    name,
                    "must be a string: the file's bytes in base64",
                ));
            }
        };
        // A data URL's prefix (`data:image/png;base64,`) is allowed.
        let b64 = match b64.split_once(";base64,") {
            Some((head, rest)) if head.starts_with("data:") => rest,
            _ => b64,
        };
        let b64: String = b64.chars().filter(|c| !c.is_ascii_whitespace()).collect();
        base64::engine::general_purpose::STANDARD
            .decode(b64.as_bytes())
            .map(Some)
            .map_err(|e| ApiError::field(name, format!("not valid base64: {e}")))
    }

    fn number(&self, name: &str) -> Result<Option<f64>, ApiError> {
        let v = match self.get(name) {
            None => return Ok(None),
            Some(Raw::Json(Value::Number(n))) => n.as_f64(),
            Some(Raw::Text(s)) => s.trim().parse::<f64>().ok(),
            Some(_) => None,
        };
        match v {
            Some(x) if x.is_finite() => Ok(Some(x)),
            _ => Err(ApiError::field(name, "must be a finite number")),
        }
    }

    fn json(&self, name: &str) -> Result<Option<Value>, ApiError> {
        match self.get(name) {
            None => Ok(None),
            Some(Raw::Json(v)) => Ok(Some(v.clone())),
            Some(Raw::Text(s)) => serde_json::from_str(s)
                .map(Some)
                .map_err(|e| ApiError::field(name, format!("not valid JSON: {e}"))),
            Some(Raw::Bytes(_)) => Err(ApiError::field(name, "must be text, not a file")),
        }
    }

    fn string(&self, name: &str) -> Result<Option<String>, ApiError> {
        match self.get(name) {
            None => Ok(None),
            Some(Raw::Json(Value::String(s))) | Some(Raw::Text(s)) => Ok(Some(s.clone())),
            Some(Raw::Bytes(b)) => String::from_utf8(b.clone())
                .map(Some)
                .map_err(|_| ApiError::field(name, "must be UTF-8 text")),
            Some(Raw::Json(_)) => Err(ApiError::field(name, "must be a string")),
        }
    }

    /// Checks every field and builds the request.
    pub fn parse(&self) -> Result<Parsed, ApiError> {
        self.parse_fields(true)
    }

    /// [`RawFields::parse`]; with `need_image` false (`POST /v1/pose`) there must be no
    /// `image` field, and the request's image is empty.
    pub fn parse_fields(&self, need_image: bool) -> Result<Parsed, ApiError> {
        let image = if need_image {
            let image = self
                .bytes("image")?
                .ok_or_else(|| ApiError::field("image", "missing: the colour image is required"))?;
            if image.is_empty() {
                return Err(ApiError::field("image", "empty"));
            }
            image
        } else {
            if self.get("image").is_some() {
                return Err(ApiError::field(
                    "image",
                    "not used here: poses need only the depth image (POST /v1/detect takes the colour image)",
                ));
            }
            Vec::new()
        };
        let depth = self.bytes("depth")?;
        if depth.as_ref().is_some_and(Vec::is_empty) {
            return Err(ApiError::field("depth", "empty"));
        }
        let depth_scale = self.number("depth_scale")?;
        if let Some(s) = depth_scale
            && s <= 0.0
        {
            return Err(ApiError::field("depth_scale", "must be positive"));
        }
        let intrinsics = self.intrinsics()?;
        let camera_to_robot = match self.json("camera_to_robot")? {
            None => None,
            Some(v) => Some(transform(&v)?),
        };
        let target = match self.get("target") {
            None => None,
            Some(Raw::Json(Value::Number(n))) => Some(Target::Index(
                n.as_u64()
                    .and_then(|i| usize::try_from(i).ok())
                    .ok_or_else(|| {
                        ApiError::field("target", "an index must be a non-negative integer")
                    })?,
            )),
            Some(_) => {
                let s = self.string("target")?.unwrap_or_default();
                Some(
                    s.parse::<Target>()
                        .map_err(|e| ApiError::field("target", e))?,
                )
            }
        };
        let last_seen = match self.json("last_seen")? {
            None => None,
            Some(v) => {
                let b = numbers(&v, "last_seen")?;
                let b: [f64; 4] = b.try_into().map_err(|_| {
                    ApiError::field("last_seen", "must be [xmin, ymin, xmax, ymax]")
                })?;
                if b[2] < b[0] || b[3] < b[1] {
                    return Err(ApiError::field(
                        "last_seen",
                        "xmax must be >= xmin and ymax >= ymin",
                    ));
                }
                Some(b)
            }
        };
        let min_score = self.number("min_score")?;
        if let Some(m) = min_score
            && !(0.0..=1.0).contains(&m)
        {
            return Err(ApiError::field("min_score", "must be in [0, 1]"));
        }
        let depth_offset_m = self.number("depth_offset_m")?.unwrap_or(0.0);
        if depth_offset_m.abs() > 10.0 {
            return Err(ApiError::field(
                "depth_offset_m",
                "must be within [-10, 10] metres",
            ));
        }
        let gripper_width_mm = self.number("gripper_width_mm")?;
        if let Some(g) = gripper_width_mm
            && g <= 0.0
        {
            return Err(ApiError::field("gripper_width_mm", "must be positive"));
        }
        let image_id = self.string("image_id")?.unwrap_or_else(|| "frame".into());
        if image_id.len() > 256 {
            return Err(ApiError::field("image_id", "at most 256 bytes"));
        }
        let depth_range_m = match self.json("depth_range_m")? {
            None => [DEFAULT_DEPTH_RANGE_M.0, DEFAULT_DEPTH_RANGE_M.1],
            Some(v) => {
                let r: [f64; 2] = numbers(&v, "depth_range_m")?.try_into().map_err(|_| {
                    ApiError::field("depth_range_m", "must be [min, max] in metres")
                })?;
                mtgrasp_geometry::camera::check_depth_range(r[0], r[1]).map_err(out_of_bounds)?;
                r
            }
        };
        Ok(Parsed {
            image,
            depth,
            depth_scale,
            intrinsics,
            camera_to_robot,
            target,
            last_seen,
            min_score: min_score.map(|m| m as f32),
            depth_offset_m,
            gripper_width_mm,
            image_id,
            depth_range_m,
        })
    }

    fn intrinsics(&self) -> Result<Option<Intrinsics>, ApiError> {
        // Either the four top-level numbers, or an object {"fx", "fy", "cx", "cy"}.
        let nested = self.json("intrinsics")?;
        let names = ["fx", "fy", "cx", "cy"];
        let mut vals = [None; 4];
        if let Some(v) = nested {
            let Value::Object(m) = v else {
                return Err(ApiError::field(
                    "intrinsics",
                    "must be an object {\"fx\", \"fy\", \"cx\", \"cy\"}",
                ));
            };
            if let Some(unknown) = m.keys().find(|k| !names.contains(&k.as_str())) {
                return Err(ApiError::field(
                    "intrinsics",
                    format!("unknown key {unknown:?}; the keys are fx, fy, cx, cy"),
                ));
            }
            for (i, n) in names.iter().enumerate() {
                if self.get(n).is_some() {
                    return Err(ApiError::field(
                        n,
                        "given both on its own and in intrinsics",
                    ));
                }
                vals[i] = m.get(*n).and_then(Value::as_f64);
                if vals[i].is_none_or(|x| !x.is_finite()) {
                    return Err(ApiError::field(
                        "intrinsics",
                        format!("{n} must be a finite number"),
                    ));
                }
            }
        } else {
            for (i, n) in names.iter().enumerate() {
                vals[i] = self.number(n)?;
            }
        }
        match vals {
            [None, None, None, None] => Ok(None),
            [Some(fx), Some(fy), Some(cx), Some(cy)] => {
                let k = Intrinsics { fx, fy, cx, cy };
                for (n, v) in [("fx", fx), ("fy", fy)] {
                    if v <= 0.0 {
                        return Err(ApiError::field(n, "focal lengths must be positive"));
                    }
                }
                Ok(Some(k))
            }
            _ => {
                let missing = names
                    .iter()
                    .zip(vals)
                    .find(|(_, v)| v.is_none())
                    .map(|(n, _)| *n)
                    .unwrap_or("fx");
                Err(ApiError::field(
                    missing,
                    "missing: give all four intrinsics fx, fy, cx, cy, or none",
                ))
            }
        }
    }
}

fn numbers(v: &Value, field: &str) -> Result<Vec<f64>, ApiError> {
    let Value::Array(a) = v else {
        return Err(ApiError::field(field, "must be an array of numbers"));
    };
    a.iter()
        .map(|x| {
            x.as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| ApiError::field(field, "must hold finite numbers only"))
        })
        .collect()
}

/// A 4x4 transform from nested rows or 16 row-major numbers, checked to be rigid.
fn transform(v: &Value) -> Result<Transform4, ApiError> {
    const F: &str = "camera_to_robot";
    let Value::Array(a) = v else {
        return Err(ApiError::field(F, "must be a 4x4 array (or 16 numbers)"));
    };
    let flat: Vec<f64> = if a.iter().all(Value::is_array) {
        if a.len() != 4 {
            return Err(ApiError::field(F, "must have 4 rows"));
        }
        let mut out = Vec::with_capacity(16);
        for row in a {
            let r = numbers(row, F)?;
            if r.len() != 4 {
                return Err(ApiError::field(F, "each row must have 4 numbers"));
            }
            out.extend(r);
        }
        out
    } else {
        numbers(v, F)?
    };
    if flat.len() != 16 {
        return Err(ApiError::field(F, "must be a 4x4 array (or 16 numbers)"));
    }
    let mut t = [[0.0; 4]; 4];
    for (i, x) in flat.into_iter().enumerate() {
        t[i / 4][i % 4] = x;
    }
    mtgrasp_geometry::camera::check_transform(&t).map_err(out_of_bounds)?;
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(body: &str) -> Result<Parsed, ApiError> {
        RawFields::from_json(body.as_bytes())?.parse()
    }

    #[test]
    fn errors_name_the_field() {
        let e = parse(r#"{"depth": "AA=="}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("image"));
        let e = parse(r#"{"image": "AA==", "fx": 1, "fy": 1, "cx": 1}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("cy"));
        let e = parse(r#"{"image": "AA==", "colour": 1}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("colour"));
        let e = parse(r#"{"image": "%%%"}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("image"));
        let e = parse(r#"{"image": "AA==", "min_score": 2}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("min_score"));
        let e = parse(
            r#"{"image": "AA==", "camera_to_robot": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}"#,
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("camera_to_robot"));
        let e = parse("[1]").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("body"));
    }

    #[test]
    fn good_fields_parse() {
        let p = parse(
            r#"{"image": "data:image/png;base64,AAEC", "intrinsics": {"fx": 600, "fy": 600, "cx": 320, "cy": 240},
                "camera_to_robot": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], "target": "cup", "depth": null}"#,
        )
        .unwrap();
        assert_eq!(p.image, [0, 1, 2]);
        assert_eq!(p.intrinsics.unwrap().cx, 320.0);
        assert_eq!(p.target, Some(Target::Class("cup".into())));
        assert_eq!(p.min_score, None);
        assert!(p.depth.is_none());
        let p = parse(r#"{"image": "AAEC", "target": 2}"#).unwrap();
        assert_eq!(p.target, Some(Target::Index(2)));
        assert_eq!(p.depth_range_m, [0.05, 10.0]);
        let p = parse(r#"{"image": "AAEC", "depth_range_m": [0.2, 20]}"#).unwrap();
        assert_eq!(p.depth_config().max_depth_m, 20.0);
    }

    #[test]
    fn unknown_intrinsics_keys_are_refused_naming_the_key() {
        let e = parse(
            r#"{"image": "AA==", "intrinsics": {"fx": 600, "fy": 600, "cx": 320, "cy": 240, "skew": 0}}"#,
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("intrinsics"));
        assert!(e.message.contains("\"skew\""), "{}", e.message);
    }

    #[test]
    fn absurd_pose_inputs_are_refused_naming_the_field() {
        let e = parse(
            r#"{"image": "AA==", "camera_to_robot": [[1,0,0,1.7e308],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}"#,
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("camera_to_robot"));
        assert!(e.message.contains("100 m"), "{}", e.message);
        for range in ["[0, 10]", "[1, 1e30]", "[2, 1]", "[1]"] {
            let e =
                parse(&format!(r#"{{"image": "AA==", "depth_range_m": {range}}}"#)).unwrap_err();
            assert_eq!(e.field.as_deref(), Some("depth_range_m"), "{range}");
        }
        let p =
            parse(r#"{"image": "AA==", "fx": 615, "fy": 615, "cx": 1e308, "cy": 240}"#).unwrap();
        let e = p.check_intrinsics_for(640, 480).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("cx"));
        let p =
            parse(r#"{"image": "AA==", "fx": 1e308, "fy": 615, "cx": 320, "cy": 240}"#).unwrap();
        let e = p.check_intrinsics_for(640, 480).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("fx"));
        let p = parse(r#"{"image": "AA==", "fx": 615, "fy": 615, "cx": 320, "cy": 240}"#).unwrap();
        assert!(p.check_intrinsics_for(640, 480).is_ok());
    }
}
