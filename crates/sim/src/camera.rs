//! The pinhole RGB-D camera above the table.
//!
//! Frames: the **world** has `z` up and the table top at `z = 0`; the **camera** frame is
//! OpenCV's (`x` right, `y` down, `z` forward along the optical axis). Pixel coordinates
//! follow the rest of mtgrasp: `x` = column, `y` = row, 0-based, and the *centre* of pixel
//! `(i, j)` is at the continuous coordinate `(i, j)` (so a centred principal point is
//! `((W - 1) / 2, (H - 1) / 2)`). Depth is the z-depth along the optical axis, metres, as
//! a RealSense reports it.

use crate::SimError;
use crate::shapes::PoseRecord;
use mtgrasp_geometry::camera::{self as geo, Intrinsics};
use rand::RngExt;
use rapier3d::glamx::Quat;
use rapier3d::math::{Mat3, Pose3, Vec3};
use serde::{Deserialize, Serialize};

/// The simulated camera's image: its size and its pinhole [`Intrinsics`] (geometry's, the
/// one intrinsics type of mtgrasp, as the robot service and `grasp_pose` take them).
///
/// The renderer and the physics work in `f32`, so the intrinsics are `f32` values: read
/// them as such with [`CameraModel::fx`] and the like, and they are stored (world files,
/// `synth.json`, `sim-bench.json`) as `f32` numbers, flat beside the size
/// (`{"width", "height", "fx", "fy", "cx", "cy"}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "StoredModel", into = "StoredModel")]
pub struct CameraModel {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal lengths and principal point (pixel-centre convention), pixels, at `f32`
    /// precision.
    pub pinhole: Intrinsics,
}

/// A [`CameraModel`] as stored: the size and the intrinsics at `f32` precision.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct StoredModel {
    width: u32,
    height: u32,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
}

impl From<StoredModel> for CameraModel {
    fn from(s: StoredModel) -> Self {
        Self::new(s.width, s.height, [s.fx, s.fy, s.cx, s.cy])
    }
}

impl From<CameraModel> for StoredModel {
    fn from(m: CameraModel) -> Self {
        Self {
            width: m.width,
            height: m.height,
            fx: m.fx(),
            fy: m.fy(),
            cx: m.cx(),
            cy: m.cy(),
        }
    }
}

impl CameraModel {
    /// A `width x height` image with focal lengths and principal point
    /// `[fx, fy, cx, cy]`, pixels.
    pub fn new(width: u32, height: u32, [fx, fy, cx, cy]: [f32; 4]) -> Self {
        Self {
            width,
            height,
            pinhole: Intrinsics {
                fx: f64::from(fx),
                fy: f64::from(fy),
                cx: f64::from(cx),
                cy: f64::from(cy),
            },
        }
    }

    /// Intel RealSense D435-like colour intrinsics (fx = fy = 615 px at 640x480), scaled to
    /// `width x height`, principal point at the image centre.
    pub fn realsense_d435(width: u32, height: u32) -> Self {
        Self::new(
            width,
            height,
            [
                615.0 * width as f32 / 640.0,
                615.0 * height as f32 / 480.0,
                (width as f32 - 1.0) / 2.0,
                (height as f32 - 1.0) / 2.0,
            ],
        )
    }

    /// Focal length along x, pixels.
    pub fn fx(&self) -> f32 {
        self.pinhole.fx as f32
    }

    /// Focal length along y, pixels.
    pub fn fy(&self) -> f32 {
        self.pinhole.fy as f32
    }

    /// Principal point column (pixel-centre convention), pixels.
    pub fn cx(&self) -> f32 {
        self.pinhole.cx as f32
    }

    /// Principal point row (pixel-centre convention), pixels.
    pub fn cy(&self) -> f32 {
        self.pinhole.cy as f32
    }

    /// Checks sizes and focal lengths.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.width < 8 || self.height < 8 || self.width > 8192 || self.height > 8192 {
            return Err(SimError::invalid(format!(
                "image size {}x{} out of range (8..8192)",
                self.width, self.height
            )));
        }
        let ok = |v: f32| v.is_finite() && v > 0.0;
        if !(ok(self.fx()) && ok(self.fy()) && self.cx().is_finite() && self.cy().is_finite()) {
            return Err(SimError::invalid(format!(
                "bad intrinsics {:?}",
                StoredModel::from(*self)
            )));
        }
        Ok(())
    }
}

/// How the camera is placed for each pile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraConfig {
    /// Image size and intrinsics.
    pub intrinsics: CameraModel,
    /// Height of the camera centre above the table for piles, `[min, max]` metres.
    pub height_range: [f32; 2],
    /// Height for single-object (Cornell-like) piles, `[min, max]` metres.
    pub single_height_range: [f32; 2],
    /// Largest tilt of the optical axis away from straight down, degrees.
    pub max_tilt_deg: f32,
    /// Largest offset of the looked-at point from the table centre, metres.
    pub target_jitter: f32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            intrinsics: CameraModel::realsense_d435(640, 480),
            height_range: [0.45, 0.60],
            single_height_range: [0.30, 0.38],
            max_tilt_deg: 8.0,
            target_jitter: 0.02,
        }
    }
}

impl CameraConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SimError> {
        self.intrinsics.validate()?;
        for (name, r) in [
            ("camera height", self.height_range),
            ("single-object camera height", self.single_height_range),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] >= 0.15 && r[1] >= r[0] && r[1] < 5.0)
            {
                return Err(SimError::invalid(format!(
                    "{name} range {r:?} must be within 0.15..5 m"
                )));
            }
        }
        if !(0.0..=30.0).contains(&self.max_tilt_deg) {
            return Err(SimError::invalid(
                "camera tilt must be within 0..30 degrees",
            ));
        }
        if !(self.target_jitter.is_finite() && self.target_jitter >= 0.0) {
            return Err(SimError::invalid("camera target jitter must be >= 0"));
        }
        Ok(())
    }

    /// A random camera for one pile.
    pub fn sample(&self, rng: &mut impl RngExt, single: bool) -> Camera {
        let r = if single {
            self.single_height_range
        } else {
            self.height_range
        };
        let height = if r[1] > r[0] {
            rng.random_range(r[0]..r[1])
        } else {
            r[0]
        };
        let tilt = if self.max_tilt_deg > 0.0 {
            rng.random_range(0.0..self.max_tilt_deg).to_radians()
        } else {
            0.0
        };
        let azimuth = rng.random_range(0.0..std::f32::consts::TAU);
        let yaw = rng.random_range(0.0..std::f32::consts::TAU);
        let j = self.target_jitter;
        let target = if j > 0.0 {
            Vec3::new(rng.random_range(-j..j), rng.random_range(-j..j), 0.0)
        } else {
            Vec3::ZERO
        };
        let back = Vec3::new(
            tilt.sin() * azimuth.cos(),
            tilt.sin() * azimuth.sin(),
            tilt.cos(),
        );
        Camera::look_at(
            self.intrinsics,
            target + back * (height / tilt.cos()),
            target,
            yaw,
        )
    }
}

/// A placed camera: intrinsics plus the camera-to-world pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image size and intrinsics.
    pub intrinsics: CameraModel,
    /// Camera-to-world pose (camera frame: x right, y down, z forward).
    pub pose: Pose3,
}

impl Camera {
    /// A camera at `eye` looking at `target`, its image x axis turned by `yaw` radians
    /// about the world z axis (the view is never parallel to z exactly in a way that
    /// matters: the yaw vector is projected onto the image plane).
    pub fn look_at(intrinsics: CameraModel, eye: Vec3, target: Vec3, yaw: f32) -> Self {
        let f = (target - eye).normalize();
        let r0 = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
        let right = (r0 - f * r0.dot(f)).normalize();
        let down = f.cross(right);
        let rot = Quat::from_mat3(&Mat3::from_cols(right, down, f)).normalize();
        Self {
            intrinsics,
            pose: Pose3::from_parts(eye, rot),
        }
    }

    /// The camera centre in the world, metres.
    pub fn centre(&self) -> Vec3 {
        self.pose.translation
    }

    /// World-from-camera rotation as a matrix (columns: right, down, forward).
    pub fn rotation_matrix(&self) -> Mat3 {
        Mat3::from_quat(self.pose.rotation)
    }

    /// The matrix taking homogeneous pixel coordinates `(x, y, 1)` to the world direction
    /// of that pixel's ray, scaled so that its component along the optical axis is 1: a ray
    /// parameter `t` along it is the z-depth.
    pub fn pixel_to_world_dir(&self) -> Mat3 {
        let k = self.intrinsics;
        let (fx, fy, cx, cy) = (k.fx(), k.fy(), k.cx(), k.cy());
        let kinv = Mat3::from_cols(
            Vec3::new(1.0 / fx, 0.0, 0.0),
            Vec3::new(0.0, 1.0 / fy, 0.0),
            Vec3::new(-cx / fx, -cy / fy, 1.0),
        );
        self.rotation_matrix() * kinv
    }

    /// Projects a world point to continuous pixel coordinates and z-depth (metres).
    /// `None` for points at or behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        let c = self.pose.inverse_transform_point(p);
        if c.z <= 1e-6 {
            return None;
        }
        let k = self.intrinsics;
        Some((
            k.fx() * c.x / c.z + k.cx(),
            k.fy() * c.y / c.z + k.cy(),
            c.z,
        ))
    }

    /// The stored form.
    pub fn record(&self) -> CameraRecord {
        CameraRecord {
            intrinsics: self.intrinsics,
            pose: PoseRecord::from_pose(&self.pose),
        }
    }
}

/// A camera as stored in a pile's world file (`World/ID.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraRecord {
    /// Image size and intrinsics.
    pub intrinsics: CameraModel,
    /// Camera-to-world pose (OpenCV camera frame).
    pub pose: PoseRecord,
}

impl CameraRecord {
    /// The camera.
    pub fn camera(&self) -> Result<Camera, SimError> {
        self.intrinsics.validate()?;
        Ok(Camera {
            intrinsics: self.intrinsics,
            pose: self.pose.to_pose()?,
        })
    }
}

/// The camera as `mtgrasp_geometry::camera` wants it: intrinsics and the camera-to-world
/// (robot) transform.
pub fn camera_frames(camera: &Camera) -> (Intrinsics, geo::Transform4) {
    let intr = camera.intrinsics.pinhole;
    let r = Mat3::from_quat(camera.pose.rotation);
    let t = camera.pose.translation;
    let c = [r.x_axis, r.y_axis, r.z_axis];
    let mut m = [[0.0f64; 4]; 4];
    for (row, out) in m.iter_mut().take(3).enumerate() {
        for (col, axis) in c.iter().enumerate() {
            out[col] = f64::from(axis[row]);
        }
        out[3] = f64::from(t[row]);
    }
    m[3][3] = 1.0;
    // Re-orthonormalise in f64 so that f32 rounding never fails the rigidity check.
    let (intr, m) = (intr, orthonormal(m));
    (intr, m)
}

fn orthonormal(mut m: geo::Transform4) -> geo::Transform4 {
    let col = |m: &geo::Transform4, j: usize| [m[0][j], m[1][j], m[2][j]];
    let norm = |v: [f64; 3]| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / l, v[1] / l, v[2] / l]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let x = norm(col(&m, 0));
    let y0 = col(&m, 1);
    let d = dot(x, y0);
    let y = norm([y0[0] - d * x[0], y0[1] - d * x[1], y0[2] - d * x[2]]);
    let z = [
        x[1] * y[2] - x[2] * y[1],
        x[2] * y[0] - x[0] * y[2],
        x[0] * y[1] - x[1] * y[0],
    ];
    for (j, v) in [x, y, z].into_iter().enumerate() {
        for (i, vi) in v.into_iter().enumerate() {
            m[i][j] = vi;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::pile_rng;
    use crate::{PileConfig, PileKind, generate_pile};
    use mtgrasp_geometry::GraspRect;
    use mtgrasp_geometry::camera::{DepthView, GraspDepthConfig, grasp_pose};

    #[test]
    fn straight_down_camera_projects_the_centre_to_the_principal_point() {
        let k = CameraModel::realsense_d435(640, 480);
        let cam = Camera::look_at(k, Vec3::new(0.0, 0.0, 0.6), Vec3::ZERO, 0.0);
        let (x, y, z) = cam.project(Vec3::ZERO).unwrap();
        assert!((x - 319.5).abs() < 1e-3 && (y - 239.5).abs() < 1e-3);
        assert!((z - 0.6).abs() < 1e-6);
        // +x world goes right, +y world goes up in the image.
        let (x2, y2, _) = cam.project(Vec3::new(0.1, 0.1, 0.0)).unwrap();
        assert!(x2 > x && y2 < y);
        assert!((x2 - x - 615.0 * 0.1 / 0.6).abs() < 1e-2);
    }

    #[test]
    fn pixel_rays_reproject_to_their_pixels() {
        let cfg = CameraConfig::default();
        let mut rng = pile_rng(5, 1, 0, 0);
        for _ in 0..20 {
            let cam = cfg.sample(&mut rng, false);
            let m = cam.pixel_to_world_dir();
            for (px, py) in [(0.0, 0.0), (639.0, 479.0), (100.5, 300.25)] {
                let d = m * Vec3::new(px, py, 1.0);
                let p = cam.centre() + d * 0.5;
                let (x, y, z) = cam.project(p).unwrap();
                assert!((x - px).abs() < 1e-2 && (y - py).abs() < 1e-2);
                assert!((z - 0.5).abs() < 1e-4, "t along the ray is the z-depth");
            }
            let axis = cam.rotation_matrix().z_axis;
            let tilt = (-axis.z).acos().to_degrees();
            assert!(tilt <= cfg.max_tilt_deg + 1e-3);
            let h = cam.centre().z;
            assert!(h >= cfg.height_range[0] - 1e-4 && h <= cfg.height_range[1] + 1e-4);
        }
    }

    /// The ground-truth grasps of simulated piles, drawn into the image as the labels are
    /// and converted back by [`grasp_pose`] (the robot service's function) through the
    /// rendered depth, land on the simulator's 3-D grasp within 5 mm in the table plane
    /// (measured: 36 grasps, worst 2.7 mm).
    #[test]
    fn ground_truth_grasps_convert_back_to_the_simulators_within_5_mm() {
        let mut checked = 0;
        let mut worst = 0.0f32;
        for (kind, index) in [(PileKind::Cluttered, 0), (PileKind::Stacking, 1)] {
            let cfg = PileConfig {
                kind,
                objects: (3, 4),
                ..PileConfig::default()
            };
            let pile = generate_pile(&cfg, 11, index).unwrap();
            let cam = pile.state.camera().unwrap();
            let jaw = cfg.grasps.gripper.jaw_size;
            for g in pile.state.positive_grasps() {
                if g.kind == crate::grasp::GraspKind::Pinch {
                    continue; // a pinch's centre is at the sheet's edge, not over it
                }
                let Some(corners) = g.image_corners(&cam, jaw) else {
                    continue;
                };
                let rect = GraspRect::from_corners(&corners).unwrap();
                let (k, to_world) = camera_frames(&cam);
                let view = DepthView {
                    width: cam.intrinsics.width as usize,
                    height: cam.intrinsics.height as usize,
                    data: &pile.frame.depth,
                };
                let Ok(pose) = grasp_pose(
                    &rect,
                    &view,
                    &k,
                    &GraspDepthConfig::default(),
                    Some(&to_world),
                ) else {
                    continue;
                };
                let p = pose.robot.unwrap().position;
                let d = ((p[0] as f32 - g.centre[0]).powi(2) + (p[1] as f32 - g.centre[1]).powi(2))
                    .sqrt();
                worst = worst.max(d);
                assert!(
                    d < 0.005,
                    "grasp of object {} is {:.1} mm off in the table plane",
                    g.object,
                    d * 1e3
                );
                checked += 1;
            }
        }
        assert!(
            checked >= 5,
            "only {checked} grasps checked (worst {worst})"
        );
    }
}
