//! The simulated robot: a parallel-jaw gripper that executes planned grasps in the rapier
//! world of a pile.
//!
//! - [`command_from_rect`]: a 2-D grasp rectangle of the camera image becomes a world
//!   gripper pose through the depth image, the intrinsics and the camera's pose, with
//!   [`mtgrasp_geometry::camera::grasp_pose`] (the one conversion the robot service uses
//!   too): centre from a robust depth statistic over the rectangle, closing axis from its
//!   angle, opening in metres from its width; the fingertips aim the gripper's
//!   [`GripperConfig::grasp_depth`] below the seen surface, never below the table.
//! - [`execute`] (`executor.rs`): the grasp in physics, and what came of it
//!   ([`Execution`], [`GraspOutcome`]).
//!
//! World frame: `z` up, the table top at `z = 0`, metres; it is the robot's base frame
//! (the camera's pose is its camera-to-robot transform).

mod executor;

pub use executor::execute;

use mtgrasp_geometry::GraspRect;
use mtgrasp_geometry::camera::{DepthView, GraspDepthConfig, GraspPose, grasp_pose};
use mtgrasp_sim::SimError;
use mtgrasp_sim::camera::{Camera, camera_frames};
use mtgrasp_sim::grasp::GripperConfig;
use rapier3d::math::Vec3;
use serde::{Deserialize, Serialize};

/// How the robot moves, metres, seconds, newtons. Its fingers (largest opening, finger
/// thickness and length, jaw size) and how far below the seen surface the fingertips aim
/// (`grasp_depth`) are the labels' gripper, a [`GripperConfig`] passed beside it
/// ([`GripperConfig::baxter`] is the paper's), so that labels and robot cannot disagree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotConfig {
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
    /// Checks the values, and that `gripper`'s fingers and descent are within what the
    /// robot can move.
    pub fn validate(&self, gripper: &GripperConfig) -> Result<(), SimError> {
        for (name, v, lo, hi) in [
            ("max opening", gripper.max_opening, 0.005, 0.5),
            ("finger thickness", gripper.finger_thickness, 0.001, 0.05),
            ("jaw size", gripper.jaw_size, 0.002, 0.1),
            ("finger length", gripper.finger_length, 0.01, 0.3),
            ("descend depth (grasp depth)", gripper.grasp_depth, 0.0, 0.1),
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

/// The world gripper command of grasp rectangle `rect` (pixels of the frame) seen by
/// `camera` in the z-depth image `depth` (metres, row-major, 0 = no reading), with the
/// metric pose it came from. The pose is [`grasp_pose`]'s in the robot (world) frame with
/// the median depth over the rectangle's central half and the fingertips the gripper's
/// `grasp_depth` past it. The command is top-down: approach `-z`, the fingertips
/// `grasp_depth` straight below the seen surface point, the pose's closing axis
/// projected onto the table plane, the tip raised to the robot's `table_clearance` when
/// lower; the opening is clamped to the gripper's.
pub fn command_from_rect(
    rect: &GraspRect,
    depth: &[f32],
    camera: &Camera,
    gripper: &GripperConfig,
    robot: &RobotConfig,
) -> Result<(GripperCommand, GraspPose), SimError> {
    let (k, to_world) = camera_frames(camera);
    let view = DepthView {
        width: camera.intrinsics.width as usize,
        height: camera.intrinsics.height as usize,
        data: depth,
    };
    let cfg = GraspDepthConfig {
        depth_offset_m: f64::from(gripper.grasp_depth),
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
    // The tips go `grasp_depth` straight down from the seen surface point (the pose's
    // position less its offset along the camera's approach), as a top-down gripper moves.
    let mut p = f(world.position) - f(world.approach) * gripper.grasp_depth;
    p.z -= gripper.grasp_depth;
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
        opening: (pose.opening_m as f32).clamp(0.002, gripper.max_opening),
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
