//! From a grasp rectangle in an RGB-D image to a metric 6-DoF gripper pose: the one
//! function ([`grasp_pose`]) that the simulator's robot and the robot service share.
//!
//! # Frames and conventions
//! - **Pixels**: as everywhere in mtgrasp, `x` = column, `y` = row, 0-based, the centre of
//!   pixel `(i, j)` at the continuous point `(i, j)`.
//! - **Camera frame**: OpenCV's. `x` right, `y` down, `z` forward along the optical axis,
//!   metres. A pixel `(u, v)` at depth `d` is the point
//!   `((u - cx) d / fx, (v - cy) d / fy, d)` ([`Intrinsics::back_project`]).
//! - **Depth**: z-depth along the optical axis in metres (what a RealSense reports once
//!   scaled), one value per pixel, row-major; 0, negative or non-finite values are holes.
//! - **Camera pose**: `camera_to_robot` is the 4x4 rigid transform of the camera in the
//!   robot's base frame (GR-ConvNet's `camera_pose.txt`): a point `p_cam` is
//!   `R p_cam + t` in the robot frame. Row-major `[[r00, r01, r02, tx], ..., [0, 0, 0, 1]]`.
//! - **Gripper frame** of a [`GraspPose`]: `x` = the **closing axis** (the direction in
//!   which the fingers move, along the rectangle's `p0 -> p1` opening edge), `z` = the
//!   **approach** (the direction in which the gripper moves to reach the object: along the
//!   camera's optical axis, into the scene), `y = z x x`. The pose's position is the point
//!   between the finger tips at the grasp depth. A grasp is pi-periodic: the closing axis
//!   and its opposite are the same grasp; the one whose image angle lies in
//!   `[-pi/2, pi/2)` is reported.
//!
//! # The depth of a grasp
//! One pixel is a poor estimate of where an object's surface is (holes, edges, noise), so
//! the depth is a robust statistic over the rectangle: the `depth_percentile` (the median
//! by default) of the valid depths inside its central part (the middle
//! `centre_fraction` of the opening times the full jaw size, which lies on the object
//! rather than beside it). The rectangle is back-projected at that depth (its opening and
//! jaw are sizes on the surface), and the pose's position lies `depth_offset_m` beyond
//! the surface along the approach (how far past the surface the finger tips close). A
//! rectangle without a single valid depth is an error.
//!
//! # What may become a pose
//! A robot must never receive a pose its camera could not have seen, so [`grasp_pose`]
//! refuses, naming the field, every input outside what a real camera and sensor give
//! (finite but absurd numbers included):
//! - **intrinsics** ([`Intrinsics::check_for_image`]): `fx` and `fy` within
//!   [`FOCAL_PER_SIDE`] (0.1 to 20) times the image's larger side (a 0.1 x side focal
//!   length is a 157-degree field of view, 20 x side a 2.9-degree one); the principal
//!   point `(cx, cy)` within the image widened by [`PRINCIPAL_POINT_MARGIN`] (half its
//!   width and height) on every side;
//! - **depth** ([`GraspDepthConfig::min_depth_m`], [`GraspDepthConfig::max_depth_m`]):
//!   the grasp's surface depth, and its finger tips after `depth_offset_m`, within the
//!   sensor's range, by default [`DEFAULT_DEPTH_RANGE_M`] (0.05 to 10 m); the range
//!   itself within `[MIN_DEPTH_LIMIT_M, MAX_DEPTH_LIMIT_M]` (1 mm to 100 m);
//! - **the rectangle**: its centre inside the image, its opening and jaw at most the
//!   image's diagonal;
//! - **`camera_to_robot`** ([`check_transform`]): a rigid transform (rotation orthonormal
//!   within [`ROTATION_TOLERANCE`], determinant +1, last row `[0, 0, 0, 1]`) whose
//!   translation is at most [`MAX_TRANSLATION_M`] (100 m) from the robot's origin.
//!
//! Small fixed-size 3-D algebra is done with `glam`'s `f64` types.

use crate::{GeometryError, GraspRect, wrap_half_pi};
use glam::{DMat3, DMat4, DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// Focal lengths `fx` and `fy` a real camera has, as multiples of the image's larger side
/// (`[0.1, 20]`: from a 157-degree to a 2.9-degree field of view across that side).
pub const FOCAL_PER_SIDE: (f64, f64) = (0.1, 20.0);
/// How far outside the image the principal point may lie, as a share of the image's
/// width (for `cx`) and height (for `cy`) on each side.
pub const PRINCIPAL_POINT_MARGIN: f64 = 0.5;
/// The sensor's depth range a pose's depth must lie in unless configured otherwise,
/// metres (a RealSense D435 reads from about 0.1 m to 10 m; 0.05 m leaves room for
/// closer sensors).
pub const DEFAULT_DEPTH_RANGE_M: (f64, f64) = (0.05, 10.0);
/// The smallest minimum depth a range may be configured with, metres.
pub const MIN_DEPTH_LIMIT_M: f64 = 0.001;
/// The largest maximum depth a range may be configured with, metres.
pub const MAX_DEPTH_LIMIT_M: f64 = 100.0;
/// The largest translation of `camera_to_robot`, metres: a camera farther than this from
/// the robot's base sees nothing the robot can reach.
pub const MAX_TRANSLATION_M: f64 = 100.0;
/// How far `R^T R` may be from the identity, entry by entry, and `det R` from 1.
pub const ROTATION_TOLERANCE: f64 = 1e-4;

/// An input outside the bounds of what may become a pose (module doc): the field it is
/// in (`fx`, `cx`, `depth`, `camera_to_robot`, ...) and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct OutOfBounds {
    /// The field (a request field of the robot service).
    pub field: &'static str,
    /// What is wrong, with the bound.
    pub message: String,
}

/// A number as a message shows it: plain when of an everyday size, else in scientific
/// notation (`1e308`, not three hundred digits).
fn shown(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        x.to_string()
    } else {
        format!("{x:e}")
    }
}

impl OutOfBounds {
    fn new(field: &'static str, message: impl Into<String>) -> Self {
        Self {
            field,
            message: message.into(),
        }
    }
}

impl From<OutOfBounds> for GeometryError {
    fn from(e: OutOfBounds) -> Self {
        GeometryError::Invalid(e.to_string())
    }
}

/// Pinhole intrinsics, pixels (pixel-centre convention: a centred principal point of a
/// `W x H` image is `((W - 1) / 2, (H - 1) / 2)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point column, pixels.
    pub cx: f64,
    /// Principal point row, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// Checks that the focal lengths are positive and everything is finite.
    pub fn validate(&self) -> Result<(), GeometryError> {
        let all = [self.fx, self.fy, self.cx, self.cy];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(GeometryError::NonFinite("camera intrinsics"));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(GeometryError::Invalid(format!(
                "focal lengths must be positive, got fx {} fy {}",
                self.fx, self.fy
            )));
        }
        Ok(())
    }

    /// Checks the intrinsics against what a real camera of a `width x height` image has
    /// (module doc): finite, `fx` and `fy` within [`FOCAL_PER_SIDE`] times the larger
    /// side, the principal point within the image widened by [`PRINCIPAL_POINT_MARGIN`].
    /// The error names the field.
    pub fn check_for_image(&self, width: usize, height: usize) -> Result<(), OutOfBounds> {
        if width == 0 || height == 0 {
            return Err(OutOfBounds::new(
                "depth",
                format!("the image is {width}x{height}: it has no pixels"),
            ));
        }
        let side = width.max(height) as f64;
        let (lo, hi) = (FOCAL_PER_SIDE.0 * side, FOCAL_PER_SIDE.1 * side);
        for (field, f) in [("fx", self.fx), ("fy", self.fy)] {
            if !(f.is_finite() && (lo..=hi).contains(&f)) {
                return Err(OutOfBounds::new(
                    field,
                    format!(
                        "{field} = {} px is not a real camera's focal length for a \
                        {width}x{height} image: it must be within [{lo}, {hi}] px \
                        ({} to {} times the larger side)",
                        shown(f),
                        FOCAL_PER_SIDE.0,
                        FOCAL_PER_SIDE.1
                    ),
                ));
            }
        }
        for (field, c, n) in [("cx", self.cx, width), ("cy", self.cy, height)] {
            let n = n as f64;
            let (lo, hi) = (
                -PRINCIPAL_POINT_MARGIN * n - 0.5,
                (1.0 + PRINCIPAL_POINT_MARGIN) * n - 0.5,
            );
            if !(c.is_finite() && (lo..=hi).contains(&c)) {
                return Err(OutOfBounds::new(
                    field,
                    format!(
                        "{field} = {} px puts the principal point too far outside the \
                        {width}x{height} image: it must be within [{lo}, {hi}] px (the image \
                        and a margin of {PRINCIPAL_POINT_MARGIN} times its size)",
                        shown(c)
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The camera-frame point of pixel `(u, v)` at z-depth `depth` metres.
    pub fn back_project(&self, u: f64, v: f64, depth: f64) -> [f64; 3] {
        [
            (u - self.cx) * depth / self.fx,
            (v - self.cy) * depth / self.fy,
            depth,
        ]
    }

    /// The pixel `(u, v)` of a camera-frame point (in front of the camera: `z > 0`).
    pub fn project(&self, p: [f64; 3]) -> (f64, f64) {
        (
            self.fx * p[0] / p[2] + self.cx,
            self.fy * p[1] / p[2] + self.cy,
        )
    }
}

/// A depth image borrowed as a row-major slice of z-depths in metres.
#[derive(Debug, Clone, Copy)]
pub struct DepthView<'a> {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width * height` values, row-major; holes are 0, negative or non-finite.
    pub data: &'a [f32],
}

impl DepthView<'_> {
    /// The valid depth at pixel `(i, j)`, if any.
    pub fn at(&self, i: i64, j: i64) -> Option<f64> {
        if i < 0 || j < 0 || i as usize >= self.width || j as usize >= self.height {
            return None;
        }
        let d = self.data[j as usize * self.width + i as usize];
        (d.is_finite() && d > 0.0).then_some(f64::from(d))
    }
}

/// How a rectangle's depth is estimated (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraspDepthConfig {
    /// Share of the opening (around the centre) whose pixels are used, in `(0, 1]`.
    /// Default 0.5.
    pub centre_fraction: f64,
    /// Which percentile of the valid depths, in `[0, 1]` (0.5 = median). Default 0.5.
    pub depth_percentile: f64,
    /// How far past the surface, along the approach, the finger tips close, metres.
    /// Default 0.
    pub depth_offset_m: f64,
    /// The sensor's nearest reading, metres: a grasp whose depth is closer is refused.
    /// Default 0.05 ([`DEFAULT_DEPTH_RANGE_M`]).
    pub min_depth_m: f64,
    /// The sensor's farthest reading, metres: a grasp whose depth (or finger tips) lies
    /// beyond is refused. Default 10 ([`DEFAULT_DEPTH_RANGE_M`]).
    pub max_depth_m: f64,
}

impl Default for GraspDepthConfig {
    fn default() -> Self {
        Self {
            centre_fraction: 0.5,
            depth_percentile: 0.5,
            depth_offset_m: 0.0,
            min_depth_m: DEFAULT_DEPTH_RANGE_M.0,
            max_depth_m: DEFAULT_DEPTH_RANGE_M.1,
        }
    }
}

impl GraspDepthConfig {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), GeometryError> {
        if !(self.centre_fraction > 0.0 && self.centre_fraction <= 1.0) {
            return Err(GeometryError::Invalid(format!(
                "centre_fraction must be in (0, 1], got {}",
                self.centre_fraction
            )));
        }
        if !(0.0..=1.0).contains(&self.depth_percentile) {
            return Err(GeometryError::Invalid(format!(
                "depth_percentile must be in [0, 1], got {}",
                self.depth_percentile
            )));
        }
        if !self.depth_offset_m.is_finite() {
            return Err(GeometryError::NonFinite("depth_offset_m"));
        }
        check_depth_range(self.min_depth_m, self.max_depth_m)?;
        Ok(())
    }
}

/// Checks a sensor depth range `[min, max]`, metres: `MIN_DEPTH_LIMIT_M <= min < max <=
/// MAX_DEPTH_LIMIT_M`. The error names the field `depth_range_m`.
pub fn check_depth_range(min: f64, max: f64) -> Result<(), OutOfBounds> {
    if !(min.is_finite()
        && max.is_finite()
        && MIN_DEPTH_LIMIT_M <= min
        && min < max
        && max <= MAX_DEPTH_LIMIT_M)
    {
        return Err(OutOfBounds::new(
            "depth_range_m",
            format!(
                "the sensor's depth range [{}, {}] m must satisfy \
                {MIN_DEPTH_LIMIT_M} <= min < max <= {MAX_DEPTH_LIMIT_M}",
                shown(min),
                shown(max)
            ),
        ));
    }
    Ok(())
}

/// A rigid transform as a row-major 4x4 matrix (the last row `[0, 0, 0, 1]`).
pub type Transform4 = [[f64; 4]; 4];

/// A gripper pose in one frame (see the module doc for the gripper axes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FramePose {
    /// The point between the finger tips, metres.
    pub position: [f64; 3],
    /// The gripper's orientation as a unit quaternion `[x, y, z, w]` (rotating the gripper
    /// frame's axes onto this frame's).
    pub orientation: [f64; 4],
    /// The closing axis (gripper `x`), a unit vector.
    pub closing_axis: [f64; 3],
    /// The approach direction (gripper `z`), a unit vector.
    pub approach: [f64; 3],
    /// Rotation of the closing axis about this frame's `z` axis, radians, from the frame's
    /// `x` axis, wrapped into `[-pi/2, pi/2)` (a grasp is pi-periodic). In the camera
    /// frame this is the rectangle's image angle.
    pub yaw: f64,
}

/// A grasp as a gripper pose, in the camera frame and (given the camera's pose) in the
/// robot's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GraspPose {
    /// In the camera frame.
    pub camera: FramePose,
    /// In the robot's base frame, when `camera_to_robot` was given.
    pub robot: Option<FramePose>,
    /// Distance between the fingers' contact lines at the grasp depth: the rectangle's
    /// opening in metres.
    pub opening_m: f64,
    /// The rectangle's jaw size in metres.
    pub jaw_m: f64,
    /// The estimated surface depth (before `depth_offset_m`), metres.
    pub surface_depth_m: f64,
    /// How many valid depth pixels the estimate used.
    pub depth_pixels: usize,
}

/// The depth statistic of the module doc over `rect`'s central part.
pub fn rect_depth(
    rect: &GraspRect,
    depth: &DepthView<'_>,
    cfg: &GraspDepthConfig,
) -> Result<(f64, usize), GeometryError> {
    cfg.validate()?;
    rect.validate()?;
    if depth.data.len() != depth.width * depth.height {
        return Err(GeometryError::Invalid(format!(
            "depth has {} values for {}x{} pixels",
            depth.data.len(),
            depth.width,
            depth.height
        )));
    }
    let (c, s) = (rect.angle.cos(), rect.angle.sin());
    let half_w = 0.5 * rect.width * cfg.centre_fraction;
    let half_h = 0.5 * rect.height;
    // The pixels whose centres fall in the central part, found over its bounding box
    // clipped to the image (so a huge rectangle costs at most the image).
    let ext_x = half_w * c.abs() + half_h * s.abs();
    let ext_y = half_w * s.abs() + half_h * c.abs();
    let clip = |v: f64, hi: usize| v.clamp(-1.0, hi as f64) as i64;
    let (x0, x1) = (
        clip((rect.cx - ext_x).floor(), depth.width),
        clip((rect.cx + ext_x).ceil(), depth.width),
    );
    let (y0, y1) = (
        clip((rect.cy - ext_y).floor(), depth.height),
        clip((rect.cy + ext_y).ceil(), depth.height),
    );
    let mut values = Vec::new();
    for j in y0..=y1 {
        for i in x0..=x1 {
            let (dx, dy) = (i as f64 - rect.cx, j as f64 - rect.cy);
            let along = dx * c + dy * s;
            let across = -dx * s + dy * c;
            if along.abs() <= half_w + 1e-9
                && across.abs() <= half_h + 1e-9
                && let Some(d) = depth.at(i, j)
            {
                values.push(d);
            }
        }
    }
    if values.is_empty() {
        // A thin rectangle may hold no pixel centre: fall back to the nearest pixel.
        if let Some(d) = depth.at(rect.cx.round() as i64, rect.cy.round() as i64) {
            return Ok((d, 1));
        }
        return Err(GeometryError::Invalid(format!(
            "no valid depth under the grasp at ({:.1}, {:.1})",
            rect.cx, rect.cy
        )));
    }
    values.sort_by(f64::total_cmp);
    let k = ((values.len() - 1) as f64 * cfg.depth_percentile).round() as usize;
    Ok((values[k], values.len()))
}

/// A rectangle the camera could have seen in a `width x height` image: its centre inside
/// the image (pixel centres `0..=width - 1`, half a pixel of margin), its opening and jaw
/// at most the image's diagonal.
fn check_rect_in_image(rect: &GraspRect, width: usize, height: usize) -> Result<(), OutOfBounds> {
    let (w, h) = (width as f64, height as f64);
    if !((-0.5..=w - 0.5).contains(&rect.cx) && (-0.5..=h - 0.5).contains(&rect.cy)) {
        return Err(OutOfBounds::new(
            "grasps",
            format!(
                "the grasp's centre ({}, {}) lies outside the {width}x{height} image",
                shown(rect.cx),
                shown(rect.cy)
            ),
        ));
    }
    let diagonal = w.hypot(h);
    if rect.width > diagonal || rect.height > diagonal {
        return Err(OutOfBounds::new(
            "grasps",
            format!(
                "the grasp is {} x {} px, larger than the {width}x{height} image's diagonal \
                ({diagonal:.1} px)",
                shown(rect.width),
                shown(rect.height)
            ),
        ));
    }
    Ok(())
}

fn frame_pose(position: DVec3, closing: DVec3, approach: DVec3) -> FramePose {
    let y = approach.cross(closing);
    let q = DQuat::from_mat3(&DMat3::from_cols(closing, y, approach)).normalize();
    FramePose {
        position: position.to_array(),
        orientation: q.to_array(),
        closing_axis: closing.to_array(),
        approach: approach.to_array(),
        yaw: wrap_half_pi(closing.y.atan2(closing.x)),
    }
}

/// Checks that `t` is a rigid transform (orthonormal rotation, last row `[0, 0, 0, 1]`)
/// with a translation of at most [`MAX_TRANSLATION_M`]: [`check_transform`], as a
/// [`GeometryError`].
pub fn validate_transform(t: &Transform4) -> Result<(), GeometryError> {
    Ok(check_transform(t)?)
}

/// Checks that `t` is a rigid transform a camera beside a robot has: every entry finite,
/// the last row `[0, 0, 0, 1]`, the rotation part orthonormal within
/// [`ROTATION_TOLERANCE`] with determinant +1 (no reflection, no scale), the translation
/// at most [`MAX_TRANSLATION_M`] long. The error names the field `camera_to_robot`.
pub fn check_transform(t: &Transform4) -> Result<(), OutOfBounds> {
    const F: &str = "camera_to_robot";
    if t.iter().flatten().any(|v| !v.is_finite()) {
        return Err(OutOfBounds::new(
            F,
            "the transform holds a non-finite number",
        ));
    }
    let last = t[3];
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-6 {
        return Err(OutOfBounds::new(
            F,
            format!("the transform's last row must be [0, 0, 0, 1], got {last:?}"),
        ));
    }
    // Entries of a rotation are within [-1, 1]; larger ones are refused before they are
    // multiplied (1e200 squared is infinite, and infinity minus infinity is NaN).
    if t[..3]
        .iter()
        .any(|row| row[..3].iter().any(|v| v.abs() > 1.0 + ROTATION_TOLERANCE))
    {
        return Err(OutOfBounds::new(
            F,
            "the transform's rotation part is not a rotation (an entry beyond [-1, 1])",
        ));
    }
    let r = rotation(t);
    let err = (r.transpose() * r - DMat3::IDENTITY).to_cols_array();
    if err.iter().any(|e| e.abs() > ROTATION_TOLERANCE) {
        return Err(OutOfBounds::new(
            F,
            format!(
                "the transform's rotation part is not a rotation (orthonormal within \
                {ROTATION_TOLERANCE}, determinant 1)"
            ),
        ));
    }
    if (r.determinant() - 1.0).abs() > ROTATION_TOLERANCE {
        return Err(OutOfBounds::new(
            F,
            format!(
                "the transform's rotation part has determinant {:.6}, not 1: it is a \
                reflection, not a rotation",
                r.determinant()
            ),
        ));
    }
    let tr = DVec3::new(t[0][3], t[1][3], t[2][3]);
    if tr.length() > MAX_TRANSLATION_M {
        return Err(OutOfBounds::new(
            F,
            format!(
                "the camera is {:.3e} m from the robot's origin; at most {MAX_TRANSLATION_M} m \
                is accepted (is the translation in metres?)",
                tr.length()
            ),
        ));
    }
    Ok(())
}

fn rotation(t: &Transform4) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(t[0][0], t[1][0], t[2][0]),
        DVec3::new(t[0][1], t[1][1], t[2][1]),
        DVec3::new(t[0][2], t[1][2], t[2][2]),
    )
}

fn matrix(t: &Transform4) -> DMat4 {
    DMat4::from_cols_array_2d(t).transpose()
}

/// The gripper pose of grasp rectangle `rect` (pixels of the depth image) seen by a
/// camera with intrinsics `k`, with the depth estimated by `cfg`; and, when
/// `camera_to_robot` is given, the same pose in the robot's base frame. See the module
/// doc for every frame and convention.
///
/// The closing axis is the rectangle's opening edge back-projected at the grasp depth
/// (so a tilted camera is handled), made orthogonal to the approach, the camera's optical
/// axis. Errors on bad intrinsics or transform, a degenerate rectangle, or no valid depth
/// under it; and on any input outside the bounds of the module doc ("What may become a
/// pose": intrinsics for the depth image's size, the sensor's depth range, the rectangle
/// inside the image, a bounded rigid transform), the message naming the field.
pub fn grasp_pose(
    rect: &GraspRect,
    depth: &DepthView<'_>,
    k: &Intrinsics,
    cfg: &GraspDepthConfig,
    camera_to_robot: Option<&Transform4>,
) -> Result<GraspPose, GeometryError> {
    k.validate()?;
    k.check_for_image(depth.width, depth.height)?;
    if let Some(t) = camera_to_robot {
        validate_transform(t)?;
    }
    cfg.validate()?;
    rect.validate()?;
    check_rect_in_image(rect, depth.width, depth.height)?;
    let (surface, pixels) = rect_depth(rect, depth, cfg)?;
    if !(cfg.min_depth_m..=cfg.max_depth_m).contains(&surface) {
        return Err(OutOfBounds::new(
            "depth",
            format!(
                "the depth under the grasp at ({:.1}, {:.1}) is {} m, outside the \
                sensor's range [{}, {}] m (depth_range_m)",
                rect.cx,
                rect.cy,
                shown(surface),
                cfg.min_depth_m,
                cfg.max_depth_m
            ),
        )
        .into());
    }
    let tips = surface + cfg.depth_offset_m;
    if tips <= 0.0 {
        return Err(GeometryError::Invalid(format!(
            "grasp depth {tips} m is not in front of the camera"
        )));
    }
    if tips > cfg.max_depth_m {
        return Err(OutOfBounds::new(
            "depth_offset_m",
            format!(
                "the finger tips would close at {tips} m, beyond the sensor's range of {} m",
                cfg.max_depth_m
            ),
        )
        .into());
    }
    let rect = GraspRect {
        angle: wrap_half_pi(rect.angle),
        ..*rect
    };
    // The rectangle lies on the surface: its centre, opening and jaw are back-projected at
    // the surface depth, and the tips go `depth_offset_m` further along the approach (not
    // along the centre pixel's ray, which off the optical axis would shift them sideways).
    let point = |u: f64, v: f64| DVec3::from_array(k.back_project(u, v, surface));
    let centre = point(rect.cx, rect.cy);
    let (c, s) = (rect.angle.cos(), rect.angle.sin());
    let (hw, hh) = (0.5 * rect.width, 0.5 * rect.height);
    let open_a = point(rect.cx - hw * c, rect.cy - hw * s);
    let open_b = point(rect.cx + hw * c, rect.cy + hw * s);
    let jaw_a = point(rect.cx + hh * s, rect.cy - hh * c);
    let jaw_b = point(rect.cx - hh * s, rect.cy + hh * c);
    let approach = DVec3::Z;
    let along = open_b - open_a;
    let closing = (along - approach * along.dot(approach)).normalize_or_zero();
    if closing == DVec3::ZERO {
        return Err(GeometryError::Invalid(
            "the grasp's opening has no direction".into(),
        ));
    }
    let centre = centre + approach * cfg.depth_offset_m;
    let camera = frame_pose(centre, closing, approach);
    let robot = camera_to_robot.map(|t| {
        let m = matrix(t);
        let r = rotation(t);
        frame_pose(
            m.transform_point3(centre),
            (r * closing).normalize(),
            (r * approach).normalize(),
        )
    });
    Ok(GraspPose {
        camera,
        robot,
        opening_m: along.length(),
        jaw_m: (jaw_b - jaw_a).length(),
        surface_depth_m: surface,
        depth_pixels: pixels,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const K: Intrinsics = Intrinsics {
        fx: 615.0,
        fy: 615.0,
        cx: 319.5,
        cy: 239.5,
    };

    fn flat(d: f32) -> Vec<f32> {
        vec![d; 640 * 480]
    }

    fn view(data: &[f32]) -> DepthView<'_> {
        DepthView {
            width: 640,
            height: 480,
            data,
        }
    }

    #[test]
    fn straight_down_the_centre_is_on_the_axis_and_sizes_scale_with_depth() {
        let data = flat(0.6);
        let rect = GraspRect::new(319.5, 239.5, 61.5, 20.0, 0.0);
        let g = grasp_pose(&rect, &view(&data), &K, &GraspDepthConfig::default(), None).unwrap();
        let p = g.camera.position;
        assert!(p[0].abs() < 1e-9 && p[1].abs() < 1e-9 && (p[2] - 0.6).abs() < 1e-6);
        // 61.5 px at 615 px/m focal length and 0.6 m: 6 cm.
        assert!((g.opening_m - 0.06).abs() < 1e-6, "{}", g.opening_m);
        assert!((g.jaw_m - 0.6 * 20.0 / 615.0).abs() < 1e-6);
        assert_eq!(g.camera.closing_axis, [1.0, 0.0, 0.0]);
        assert_eq!(g.camera.approach, [0.0, 0.0, 1.0]);
        assert!(g.camera.yaw.abs() < 1e-12);
        assert!(g.robot.is_none());
    }

    #[test]
    fn depth_is_a_robust_statistic_not_one_pixel() {
        let mut data = flat(0.8);
        // A box top at 0.55 m under the rectangle, with a hole and a spike at the centre.
        for j in 220..260 {
            for i in 290..350 {
                data[j * 640 + i] = 0.55;
            }
        }
        data[240 * 640 + 320] = 0.0;
        data[239 * 640 + 319] = 3.0;
        let rect = GraspRect::new(319.5, 239.5, 90.0, 20.0, 0.0);
        let (d, n) = rect_depth(&rect, &view(&data), &GraspDepthConfig::default()).unwrap();
        assert!((d - 0.55).abs() < 1e-6, "{d}");
        assert!(n > 500, "{n}");
        let cfg = GraspDepthConfig {
            depth_offset_m: 0.02,
            ..GraspDepthConfig::default()
        };
        let g = grasp_pose(&rect, &view(&data), &K, &cfg, None).unwrap();
        assert!((g.camera.position[2] - 0.57).abs() < 1e-6);
        assert!((g.surface_depth_m - 0.55).abs() < 1e-6);
    }

    #[test]
    fn the_depth_offset_moves_the_tips_along_the_approach_and_keeps_the_sizes() {
        // Off the optical axis, the tips go straight along the approach (camera z): the
        // same x, y as the surface point, and the opening is measured on the surface.
        let data = flat(0.5);
        let rect = GraspRect::new(500.0, 100.0, 61.5, 20.0, 0.3);
        let at = |offset: f64| {
            let cfg = GraspDepthConfig {
                depth_offset_m: offset,
                ..GraspDepthConfig::default()
            };
            grasp_pose(&rect, &view(&data), &K, &cfg, None).unwrap()
        };
        let (surface, deep) = (at(0.0), at(0.03));
        let (p, q) = (surface.camera.position, deep.camera.position);
        assert!(
            (q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12,
            "{p:?} {q:?}"
        );
        assert!((q[2] - p[2] - 0.03).abs() < 1e-12);
        assert!((deep.opening_m - surface.opening_m).abs() < 1e-12);
        assert!((surface.opening_m - 61.5 * 0.5 / 615.0).abs() < 1e-9);
    }

    #[test]
    fn no_valid_depth_and_bad_inputs_are_errors() {
        let data = flat(0.0);
        let rect = GraspRect::new(100.0, 100.0, 30.0, 10.0, 0.3);
        let cfg = GraspDepthConfig::default();
        let e = grasp_pose(&rect, &view(&data), &K, &cfg, None).unwrap_err();
        assert!(e.to_string().contains("no valid depth"), "{e}");
        let data = flat(0.5);
        let bad_k = Intrinsics { fx: 0.0, ..K };
        assert!(grasp_pose(&rect, &view(&data), &bad_k, &cfg, None).is_err());
        let mut t = [[0.0; 4]; 4];
        t[3][3] = 1.0;
        t[0][0] = 2.0;
        t[1][1] = 1.0;
        t[2][2] = 1.0;
        let e = grasp_pose(&rect, &view(&data), &K, &cfg, Some(&t)).unwrap_err();
        assert!(e.to_string().contains("rotation"), "{e}");
        let short = DepthView {
            width: 640,
            height: 480,
            data: &data[..10],
        };
        assert!(grasp_pose(&rect, &short, &K, &cfg, None).is_err());
        // A rectangle far off the image costs nothing and finds no depth.
        let far = GraspRect::new(1e9, 1e9, 1e8, 1e8, 0.0);
        assert!(grasp_pose(&far, &view(&data), &K, &cfg, None).is_err());
    }

    #[test]
    fn robot_frame_applies_the_camera_pose() {
        // Camera 1 m above the robot base, looking straight down: camera x = robot x,
        // camera y = robot -y, camera z = robot -z.
        let t: Transform4 = [
            [1.0, 0.0, 0.0, 0.3],
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let data = flat(0.9);
        let rect = GraspRect::new(319.5 + 61.5, 239.5, 40.0, 10.0, 0.5);
        let g = grasp_pose(
            &rect,
            &view(&data),
            &K,
            &GraspDepthConfig::default(),
            Some(&t),
        )
        .unwrap();
        let r = g.robot.unwrap();
        // 61.5 px right at 0.9 m: 9 cm along camera x; 0.9 m below the camera: z = 0.1.
        assert!((r.position[0] - 0.39).abs() < 1e-6, "{:?}", r.position);
        assert!(r.position[1].abs() < 1e-9 && (r.position[2] - 0.1).abs() < 1e-6);
        assert!((r.approach[2] + 1.0).abs() < 1e-9);
        // Image angle 0.5 (clockwise on screen) is -0.5 about the robot's up axis.
        assert!((r.yaw + 0.5).abs() < 1e-9, "{}", r.yaw);
        let q = DQuat::from_array(r.orientation);
        let x = q * DVec3::X;
        assert!((x - DVec3::from_array(r.closing_axis)).length() < 1e-9);
    }

    /// The field an out-of-bounds pose names.
    fn field_of(e: &GeometryError) -> String {
        e.to_string()
            .split(':')
            .next()
            .unwrap_or_default()
            .to_string()
    }

    #[test]
    fn absurd_but_finite_intrinsics_are_refused_naming_the_field() {
        let data = flat(0.6);
        let rect = GraspRect::new(319.5, 239.5, 61.5, 20.0, 0.0);
        let cfg = GraspDepthConfig::default();
        let cases = [
            (Intrinsics { cx: 1e308, ..K }, "cx"),
            (Intrinsics { cy: -1e308, ..K }, "cy"),
            (Intrinsics { cx: 2000.0, ..K }, "cx"),
            (Intrinsics { fx: 1e308, ..K }, "fx"),
            (Intrinsics { fy: 1e-3, ..K }, "fy"),
            (Intrinsics { fx: 20_000.0, ..K }, "fx"),
        ];
        for (k, field) in cases {
            let e = grasp_pose(&rect, &view(&data), &k, &cfg, None).unwrap_err();
            assert_eq!(field_of(&e), field, "{k:?}: {e}");
            assert!(!e.to_string().contains("no direction"), "{e}");
        }
        // A real camera's numbers pass, principal point off-centre included.
        let k = Intrinsics {
            fx: 380.0,
            fy: 380.0,
            cx: 300.0,
            cy: 250.0,
        };
        assert!(k.check_for_image(640, 480).is_ok());
        assert!(K.check_for_image(640, 480).is_ok());
        assert_eq!(K.check_for_image(0, 480).unwrap_err().field, "depth");
    }

    #[test]
    fn depth_outside_the_sensor_range_is_refused_naming_the_field() {
        let rect = GraspRect::new(319.5, 239.5, 61.5, 20.0, 0.0);
        let cfg = GraspDepthConfig::default();
        for d in [1e30f32, 10.5, 0.01] {
            let data = flat(d);
            let e = grasp_pose(&rect, &view(&data), &K, &cfg, None).unwrap_err();
            assert_eq!(field_of(&e), "depth", "{d}: {e}");
            assert!(e.to_string().contains("range"), "{e}");
        }
        // A farther sensor's range is configured.
        let far = GraspDepthConfig {
            max_depth_m: 20.0,
            ..cfg
        };
        let data = flat(15.0);
        let g = grasp_pose(&rect, &view(&data), &K, &far, None).unwrap();
        assert!((g.camera.position[2] - 15.0).abs() < 1e-6);
        // The tips past the range are refused too.
        let deep = GraspDepthConfig {
            depth_offset_m: 0.5,
            ..cfg
        };
        let data = flat(9.8);
        let e = grasp_pose(&rect, &view(&data), &K, &deep, None).unwrap_err();
        assert_eq!(field_of(&e), "depth_offset_m", "{e}");
        // The range itself is bounded.
        for (lo, hi) in [(0.0, 10.0), (1.0, 0.5), (0.05, 1e30), (f64::NAN, 1.0)] {
            let bad = GraspDepthConfig {
                min_depth_m: lo,
                max_depth_m: hi,
                ..cfg
            };
            let e = bad.validate().unwrap_err();
            assert!(e.to_string().starts_with("depth_range_m"), "{e}");
        }
    }

    #[test]
    fn camera_to_robot_must_be_a_bounded_rigid_transform() {
        let id = |tx: f64| -> Transform4 {
            [
                [1.0, 0.0, 0.0, tx],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ]
        };
        assert!(check_transform(&id(99.0)).is_ok());
        let e = check_transform(&id(1.7e308)).unwrap_err();
        assert_eq!(e.field, "camera_to_robot");
        assert!(e.message.contains("at most 100 m"), "{e}");
        let e = check_transform(&id(150.0)).unwrap_err();
        assert!(e.message.contains("at most 100 m"), "{e}");
        // A reflection is orthonormal but not a rotation.
        let mut m = id(0.0);
        m[2][2] = -1.0;
        let e = check_transform(&m).unwrap_err();
        assert!(e.message.contains("determinant"), "{e}");
        // Huge entries are refused before they overflow.
        let mut m = id(0.0);
        m[0][1] = 1e200;
        let e = check_transform(&m).unwrap_err();
        assert!(e.message.contains("not a rotation"), "{e}");
        // Through grasp_pose, the field is named.
        let data = flat(0.6);
        let rect = GraspRect::new(319.5, 239.5, 61.5, 20.0, 0.0);
        let cfg = GraspDepthConfig::default();
        let e = grasp_pose(&rect, &view(&data), &K, &cfg, Some(&id(1.7e308))).unwrap_err();
        assert_eq!(field_of(&e), "camera_to_robot", "{e}");
    }

    #[test]
    fn a_rectangle_the_camera_could_not_see_is_refused() {
        let data = flat(0.6);
        let cfg = GraspDepthConfig::default();
        for rect in [
            GraspRect::new(-10.0, 240.0, 30.0, 10.0, 0.0),
            GraspRect::new(320.0, 480.0, 30.0, 10.0, 0.0),
            GraspRect::new(320.0, 240.0, 2000.0, 10.0, 0.0),
        ] {
            let e = grasp_pose(&rect, &view(&data), &K, &cfg, None).unwrap_err();
            assert_eq!(field_of(&e), "grasps", "{rect:?}: {e}");
        }
    }

    proptest! {
        /// Whatever finite numbers come in, a pose that comes out is one the camera could
        /// have seen: in the sensor's range, projecting back into the image, within reach
        /// of the robot's frame; everything else is an error naming a field.
        #[test]
        fn any_finite_input_gives_a_seeable_pose_or_a_named_error(
            fx in prop_oneof![1e-3f64..1e5, Just(1e308), Just(615.0)],
            fy in prop_oneof![1e-3f64..1e5, Just(615.0)],
            cx in prop_oneof![-1e308f64..1e308, -1e4f64..1e4, Just(319.5)],
            cy in prop_oneof![-1e4f64..1e4, Just(239.5)],
            d in prop_oneof![0.001f32..100.0, Just(1e30f32), Just(0.6f32)],
            tx in prop_oneof![-1e308f64..1e308, -200.0f64..200.0],
            u in -100.0f64..800.0, v in -100.0f64..600.0, w in 1.0f64..1000.0,
        ) {
            let k = Intrinsics { fx, fy, cx, cy };
            let data = flat(d);
            let rect = GraspRect::new(u, v, w, 10.0, 0.2);
            let t: Transform4 = [
                [1.0, 0.0, 0.0, tx],
                [0.0, -1.0, 0.0, 0.0],
                [0.0, 0.0, -1.0, 1.0],
                [0.0, 0.0, 0.0, 1.0],
            ];
            let cfg = GraspDepthConfig::default();
            match grasp_pose(&rect, &view(&data), &k, &cfg, Some(&t)) {
                Ok(g) => {
                    let p = g.camera.position;
                    prop_assert!((cfg.min_depth_m..=cfg.max_depth_m).contains(&p[2]));
                    let (pu, pv) = k.project(p);
                    prop_assert!((-0.5..=639.5).contains(&pu) && (-0.5..=479.5).contains(&pv));
                    let r = g.robot.unwrap().position;
                    let n = DVec3::from_array(r).length();
                    prop_assert!(n.is_finite() && n < 1e4, "{r:?}");
                    prop_assert!(g.opening_m.is_finite() && g.opening_m < 1e3);
                }
                Err(e) => {
                    let field = field_of(&e);
                    prop_assert!(
                        ["fx", "fy", "cx", "cy", "depth", "camera_to_robot", "grasps"]
                            .contains(&field.as_str()),
                        "{e}"
                    );
                }
            }
        }

        /// A pose round-trips through projection: the position projects back to the
        /// rectangle's centre, and the closing axis's ends to its opening edge's ends.
        #[test]
        fn pose_round_trips_through_projection(
            cx in 50.0f64..590.0, cy in 50.0f64..430.0, w in 5.0f64..80.0,
            h in 3.0f64..30.0, angle in -3.0f64..3.0, d in 0.3f32..1.5,
        ) {
            let data = flat(d);
            let rect = GraspRect::new(cx, cy, w, h, angle);
            let g = grasp_pose(&rect, &view(&data), &K, &GraspDepthConfig::default(), None)
                .unwrap();
            let (u, v) = K.project(g.camera.position);
            prop_assert!((u - cx).abs() < 1e-6 && (v - cy).abs() < 1e-6);
            let p = DVec3::from_array(g.camera.position);
            let a = DVec3::from_array(g.camera.closing_axis);
            let (u1, v1) = K.project((p + a * g.opening_m * 0.5).to_array());
            let (u0, v0) = K.project((p - a * g.opening_m * 0.5).to_array());
            prop_assert!(((u1 - u0).hypot(v1 - v0) - w).abs() < 1e-6);
            prop_assert!((g.camera.yaw - wrap_half_pi(angle)).abs() < 1e-9);
        }
    }
}
