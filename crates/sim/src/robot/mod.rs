//! The simulated robot: a parallel-jaw gripper that executes planned grasps in the rapier
//! world of a pile.
//!
//! - [`command_from_rect`]: a 2-D grasp rectangle of the camera image becomes a world
//!   gripper pose through the depth image, the intrinsics and the camera's pose, with
//!   [`mtgrasp_geometry::camera::grasp_pose`] (the one conversion the robot service uses
//!   too): centre from a robust depth statistic over the rectangle, closing axis from its
//!   angle, opening in metres from its width; the fingertips aim
//!   [`RobotConfig::descend_depth`] below the seen surface, never below the table.
//! - [`execute`] (`executor.rs`): the grasp in physics, and what came of it
//!   ([`Execution`], [`GraspOutcome`]).
//!
//! World frame: `z` up, the table top at `z = 0`, metres; it is the robot's base frame
//! (the camera's pose is its camera-to-robot transform).

mod executor;

pub use executor::execute;

use crate::SimError;
use crate::camera::Camera;
use crate::grasp::GripperConfig;
use mtgrasp_geometry::GraspRect;
use mtgrasp_geometry::camera::{DepthView, GraspDepthConfig, GraspPose, Intrinsics, grasp_pose};
use rapier3d::math::{Mat3, Vec3};
use serde::{Deserialize, Serialize};

/// The gripper and how it moves, metres, seconds, newtons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotConfig {
    /// Largest opening between the finger pads (the paper's Baxter: 75 mm).
    pub max_opening: f32,
    /// Finger thickness along the closing axis.
    pub finger_thickness: f32,
    /// Finger pad size across the closing axis (the rectangle's jaw).
    pub jaw_size: f32,
    /// Finger length below the palm.
    pub finger_length: f32,
    /// How far below the seen surface (the rectangle's depth) the fingertips aim.
    pub descend_depth: f32,
    /// Lowest fingertip height above the table.
    pub table_clearance: f32,
    /// The fingertips start this far above the highest object.
    pub approach_clearance: f32,
    /// Finger travel per physics step while descending and lifting.
    pub move_step: f32,
    /// Finger travel per physics step while closing.
    pub close_step: f32,
    /// A finger touches an object closer than this.
    pub touch_distance: f32,
    /// How far the gripper lifts.
    pub lift: f32,
    /// The object counts as lifted when it rose at least this much and stayed between the
    /// fingers.
    pub min_lift: f32,
    /// Physics steps the gripper holds still after the lift.
    pub hold_steps: u32,
    /// The closing force of each finger, N (bounds the friction that holds the object).
    pub grip_force_n: f32,
    /// Friction coefficient of the finger pads.
    pub pad_friction: f32,
    /// Physics time step while the robot moves, seconds.
    pub dt: f32,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            max_opening: 0.075,
            finger_thickness: 0.008,
            jaw_size: 0.02,
            finger_length: 0.05,
            descend_depth: 0.02,
            table_clearance: 0.001,
            approach_clearance: 0.01,
            move_step: 0.001,
            close_step: 0.0005,
            touch_distance: 0.0005,
            lift: 0.10,
            min_lift: 0.08,
            hold_steps: 30,
            grip_force_n: 20.0,
            pad_friction: 0.8,
            dt: 1.0 / 120.0,
        }
    }
}

impl RobotConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), SimError> {
        for (name, v, lo, hi) in [
            ("max opening", self.max_opening, 0.005, 0.5),
            ("finger thickness", self.finger_thickness, 0.001, 0.05),
            ("jaw size", self.jaw_size, 0.002, 0.1),
            ("finger length", self.finger_length, 0.01, 0.3),
            ("descend depth", self.descend_depth, 0.0, 0.1),
            ("table clearance", self.table_clearance, 0.0, 0.02),
            ("approach clearance", self.approach_clearance, 0.0, 0.2),
            ("move step", self.move_step, 1e-4, 0.01),
            ("close step", self.close_step, 1e-4, 0.01),
            ("touch distance", self.touch_distance, 0.0, 0.005),
            ("lift", self.lift, 0.01, 0.5),
            ("grip force", self.grip_force_n, 0.1, 1000.0),
            ("pad friction", self.pad_friction, 0.0, 5.0),
            ("time step", self.dt, 1e-4, 0.05),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(SimError::invalid(format!(
                    "robot {name} must be within {lo}..{hi}, got {v}"
                )));
            }
        }
        if !(self.min_lift > 0.0 && self.min_lift <= self.lift) {
            return Err(SimError::invalid("robot min lift must be within 0..lift"));
        }
        if self.hold_steps > 10_000 {
            return Err(SimError::invalid("robot hold steps must be at most 10000"));
        }
        Ok(())
    }
}

impl RobotConfig {
    /// The labeller's gripper for this robot: `base` with the robot's largest opening, jaw
    /// size, finger thickness and finger length, and its descent (the fingertips
    /// `descend_depth` below the seen surface, no deeper), so that labels and robot share
    /// the fingers and where they go.
    pub fn label_gripper(&self, base: GripperConfig) -> GripperConfig {
        GripperConfig {
            max_opening: self.max_opening,
            jaw_size: self.jaw_size,
            finger_thickness: self.finger_thickness,
            finger_length: self.finger_length,
            grasp_depth: self.descend_depth,
            max_grasp_depth: self.descend_depth,
            ..base
        }
    }
}

/// Where and how the gripper grasps, in the world (robot base) frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GripperCommand {
    /// The point between the fingertips at the grasp depth, metres.
    pub position: [f32; 3],
    /// The closing axis, unit (the fingers move along it).
    pub closing: [f32; 3],
    /// The approach direction, unit (into the pile, roughly `-z`).
    pub approach: [f32; 3],
    /// Opening between the pads before closing, metres (at most the gripper's).
    pub opening: f32,
}

impl GripperCommand {
    /// A vertical top-down grasp at `position` closing along yaw `angle`.
    pub fn top_down(position: [f32; 3], angle: f32, opening: f32) -> Self {
        Self {
            position,
            closing: [angle.cos(), angle.sin(), 0.0],
            approach: [0.0, 0.0, -1.0],
            opening,
        }
    }

    /// Checks that the command is finite, its axes unit and orthogonal, and the approach
    /// points down.
    pub fn validate(&self) -> Result<(), SimError> {
        let (x, z) = (
            Vec3::from_array(self.closing),
            Vec3::from_array(self.approach),
        );
        let p = Vec3::from_array(self.position);
        if !(p.is_finite() && x.is_finite() && z.is_finite() && self.opening.is_finite()) {
            return Err(SimError::invalid("gripper command is not finite"));
        }
        if (x.length() - 1.0).abs() > 1e-3 || (z.length() - 1.0).abs() > 1e-3 {
            return Err(SimError::invalid("gripper axes must be unit vectors"));
        }
        if x.dot(z).abs() > 1e-3 || z.z > -0.5 {
            return Err(SimError::invalid(
                "gripper approach must point down and be orthogonal to the closing axis",
            ));
        }
        if self.opening <= 0.0 {
            return Err(SimError::invalid("gripper opening must be positive"));
        }
        Ok(())
    }
}

/// The camera as `mtgrasp_geometry::camera` wants it: intrinsics and the camera-to-world
/// (robot) transform.
pub fn camera_frames(camera: &Camera) -> (Intrinsics, mtgrasp_geometry::camera::Transform4) {
    let k = camera.intrinsics;
    let intr = Intrinsics {
        fx: f64::from(k.fx),
        fy: f64::from(k.fy),
        cx: f64::from(k.cx),
        cy: f64::from(k.cy),
    };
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

fn orthonormal(
    mut m: mtgrasp_geometry::camera::Transform4,
) -> mtgrasp_geometry::camera::Transform4 {
    let col = |m: &mtgrasp_geometry::camera::Transform4, j: usize| [m[0][j], m[1][j], m[2][j]];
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

/// The world gripper command of grasp rectangle `rect` (pixels of the frame) seen by
/// `camera` in the z-depth image `depth` (metres, row-major, 0 = no reading), with the
/// metric pose it came from. The pose is [`grasp_pose`]'s in the robot (world) frame with
/// the median depth over the rectangle's central half and the fingertips
/// `descend_depth` past it. The command is top-down: approach `-z`, the fingertips
/// `descend_depth` straight below the seen surface point, the pose's closing axis
/// projected onto the table plane, the tip raised to `table_clearance` when lower; the
/// opening is clamped to the gripper's.
pub fn command_from_rect(
    rect: &GraspRect,
    depth: &[f32],
    camera: &Camera,
    robot: &RobotConfig,
) -> Result<(GripperCommand, GraspPose), SimError> {
    let (k, to_world) = camera_frames(camera);
    let view = DepthView {
        width: camera.intrinsics.width as usize,
        height: camera.intrinsics.height as usize,
        data: depth,
    };
    let cfg = GraspDepthConfig {
        depth_offset_m: f64::from(robot.descend_depth),
        ..GraspDepthConfig::default()
    };
    let pose = grasp_pose(rect, &view, &k, &cfg, Some(&to_world))
        .map_err(|e| SimError::invalid(format!("grasp pose: {e}")))?;
    let world = pose
        .robot
        .ok_or_else(|| SimError::invalid("grasp pose without a robot frame"))?;
    let f = |v: [f64; 3]| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
    // The simulated robot grasps top-down, as the labels assume: the approach is the
    // world's -z (the camera looks within a few degrees of straight down) and the closing
    // axis the pose's, projected onto the table plane.
    // The tips go `descend_depth` straight down from the seen surface point (the pose's
    // position less its offset along the camera's approach), as a top-down gripper moves.
    let mut p = f(world.position) - f(world.approach) * robot.descend_depth;
    p.z -= robot.descend_depth;
    let x = f(world.closing_axis).with_z(0.0).normalize_or_zero();
    if x == Vec3::ZERO {
        return Err(SimError::invalid("the grasp closes along the vertical"));
    }
    let z = Vec3::new(0.0, 0.0, -1.0);
    p.z = p.z.max(robot.table_clearance);
    let cmd = GripperCommand {
        position: p.to_array(),
        closing: x.to_array(),
        approach: z.to_array(),
        opening: (pose.opening_m as f32).clamp(0.002, robot.max_opening),
    };
    cmd.validate()?;
    Ok((cmd, pose))
}

/// What came of one grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspOutcome {
    /// An object rose with the gripper and stayed between the fingers.
    Lifted,
    /// The fingers closed on nothing.
    ClosedOnAir,
    /// Only one finger met an object (the other closed on air or rested on top).
    OneFinger,
    /// The two fingers met different objects.
    TwoObjects,
    /// Both fingers met the object, but the contacts are outside the friction cone.
    NotAntipodal,
    /// The grip's friction cannot carry the object's weight, or it fell during the lift.
    Slipped,
}

impl GraspOutcome {
    /// The outcome in words.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Lifted => "lifted",
            Self::ClosedOnAir => "closed on air",
            Self::OneFinger => "only one finger met the object",
            Self::TwoObjects => "the fingers met different objects",
            Self::NotAntipodal => "contacts outside the friction cone",
            Self::Slipped => "slipped",
        }
    }
}

/// The result of [`execute`].
#[derive(Debug, Clone, PartialEq)]
pub struct Execution {
    /// What came of it.
    pub outcome: GraspOutcome,
    /// The object lifted (index into the objects given), when [`GraspOutcome::Lifted`].
    pub lifted: Option<usize>,
    /// What each finger's pad met while closing (`[-closing side, +closing side]`).
    pub touched: [Option<usize>; 2],
    /// Whether each finger stopped on something before reaching its depth.
    pub blocked: [bool; 2],
    /// Other objects that rose with the gripper (lying on the lifted one).
    pub carried: Vec<usize>,
    /// Every object's pose after the pile settled again without the lifted object
    /// (`None` for it, and for objects that fell off the table).
    pub poses: Vec<Option<rapier3d::math::Pose3>>,
    /// Objects that left the table top.
    pub fell_off: Vec<usize>,
    /// Largest displacement of an object that was not lifted, metres (a knocked pile).
    pub max_displacement: f32,
    /// Physics steps taken.
    pub steps: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PileConfig, PileKind, generate_pile};
    use mtgrasp_geometry::GraspRect;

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
