//! One paired frame through the shared front-door code: the messages to a request
//! ([`Parsed`], the same checks as `POST /v1/detect`), the network input, and from the
//! network's scene the answer ([`mtgrasp_api::answer::answer`], the very function `serve`
//! answers with) and the messages published for it.

use crate::frame;
use crate::msg::{CameraInfo, Header, Image, Point, Pose, PoseArray, PoseStamped, Quaternion};
use crate::params::Params;
use mtgrasp_api::answer::{Gates, answer};
use mtgrasp_api::decode::{check_same_size, prepare_input};
use mtgrasp_api::{ApiError, DetectResponse, Parsed};
use mtgrasp_data::DepthImage;
use mtgrasp_geometry::camera::FramePose;
use mtgrasp_model::{InputTransform, ModelConfig};
use mtgrasp_scene::{Scene, Target};

/// A colour image with its paired depth image and the latest camera calibration.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The colour image.
    pub colour: Image,
    /// The depth image paired with it (none when the node runs on colour only).
    pub depth: Option<Image>,
    /// The latest `CameraInfo` when the frame was paired.
    pub info: Option<CameraInfo>,
}

/// A frame ready for the network.
#[derive(Debug)]
pub struct Prepared {
    /// The request the answer is built for.
    pub parsed: Parsed,
    /// The depth image, metres.
    pub depth: Option<DepthImage>,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The colour image's header (stamp and optical frame).
    pub header: Header,
    /// The network input.
    pub input: Vec<f32>,
    /// Its transform from the image.
    pub transform: InputTransform,
}

/// What is published for one frame.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// The answer (`POST /v1/detect`'s).
    pub answer: DetectResponse,
    /// The paired grasps' poses, best first.
    pub grasps: PoseArray,
    /// The pose of the plan's next pick, when there is a plan whose first pick has a pose.
    pub next_pick: Option<PoseStamped>,
}

/// The answer's `image` for a frame: its stamp, `SEC.NANOSEC`.
pub fn image_id(h: &Header) -> String {
    format!("{}.{:09}", h.stamp.sec, h.stamp.nanosec)
}

/// Checks and decodes a frame and prepares the network input, with the node's parameters
/// and current target. Every size from the wire is checked before it sizes anything
/// ([`frame`]).
pub fn prepare(
    f: &Frame,
    params: &Params,
    target: Option<&Target>,
    cfg: &ModelConfig,
) -> Result<Prepared, ApiError> {
    let rgb = frame::colour(&f.colour, &params.limits)?;
    let (width, height) = rgb.dimensions();
    let depth = match &f.depth {
        None => None,
        Some(d) => {
            let d = frame::depth(d, &params.limits)?;
            check_same_size(&d, width, height)?;
            Some(d)
        }
    };
    let intrinsics = match &f.info {
        Some(i) => Some(frame::intrinsics(i, width, height)?),
        None => None,
    };
    let parsed = Parsed {
        intrinsics,
        camera_to_robot: params.camera_to_robot,
        target: target.cloned(),
        min_score: params.min_score,
        depth_offset_m: params.depth_offset_m,
        gripper_width_mm: params.gripper_width_mm,
        depth_range_m: params.depth_range_m,
        ..Parsed::with_defaults(image_id(&f.colour.header))
    };
    let (input, transform) = prepare_input(&rgb, depth.as_ref(), cfg)?;
    Ok(Prepared {
        parsed,
        depth,
        width,
        height,
        header: f.colour.header.clone(),
        input,
        transform,
    })
}

fn pose(p: &FramePose) -> Pose {
    let [x, y, z] = p.position;
    let [qx, qy, qz, qw] = p.orientation;
    Pose {
        position: Point { x, y, z },
        orientation: Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        },
    }
}

/// The answer for a prepared frame and its scene, and the pose messages: in the robot
/// base frame (`frame_id` of the parameters) when `camera_to_robot` is set, else in the
/// image's optical frame; stamped with the image's stamp.
///
/// A target the frame cannot plan for (an object index beyond its objects) does not drop
/// the frame, as it is a 400 for `serve`: the frame is answered without a plan, with a note
/// saying why.
pub fn finish(
    p: &Prepared,
    scene: &Scene,
    frame_id: &str,
    gates: Gates,
) -> Result<Outputs, ApiError> {
    let run = |parsed: &Parsed, notes| {
        answer(
            parsed,
            scene,
            p.depth.as_ref(),
            p.width,
            p.height,
            notes,
            gates,
        )
    };
    let answer = match run(&p.parsed, Vec::new()) {
        Err(e) if e.field.as_deref() == Some("target") && p.parsed.target.is_some() => {
            let untargeted = Parsed {
                target: None,
                ..p.parsed.clone()
            };
            run(&untargeted, vec![format!("no plan: {}", e.message)])?
        }
        other => other?,
    };
    let robot = p.parsed.camera_to_robot.is_some();
    let header = Header {
        stamp: p.header.stamp,
        frame_id: if robot {
            frame_id.to_string()
        } else {
            p.header.frame_id.clone()
        },
    };
    let pose_of = |i: usize| -> Option<Pose> {
        let g = answer.objects.get(i)?.pose.as_ref()?;
        match (&g.robot, robot) {
            (Some(r), true) => Some(pose(r)),
            (_, false) => Some(pose(&g.camera)),
            (None, true) => None,
        }
    };
    let grasps = PoseArray {
        header: header.clone(),
        poses: (0..answer.objects.len()).filter_map(pose_of).collect(),
    };
    let next_pick = answer
        .plan
        .as_ref()
        .and_then(|plan| plan.steps.first())
        .and_then(|s| pose_of(s.object))
        .map(|pose| PoseStamped { header, pose });
    Ok(Outputs {
        answer,
        grasps,
        next_pick,
    })
}
