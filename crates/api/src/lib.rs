//! What the two front doors onto `mtgrasp-infer` share, and nothing else: the request
//! fields and their validation, the answer's shape, and building that answer from a
//! network's scene. `mtgrasp serve` (HTTP, `mtgrasp-serve`) and `mtgrasp ros2` (ROS 2,
//! `mtgrasp-ros2`) both take their requests through it, so that a frame gets the same
//! checks and the same JSON answer whichever door it came in by.
//!
//! - [`request`]: `POST /v1/detect`'s fields (JSON or multipart, parsed into [`Parsed`])
//!   and the answer types ([`DetectResponse`]).
//! - [`decode`]: image files to pixels within [`ImageLimits`] (sizes read from the
//!   headers before any pixel is allocated) and the network input.
//! - [`answer`]: a [`mtgrasp_scene::Scene`] to a [`DetectResponse`] (confident view,
//!   plan, metric poses through [`mtgrasp_geometry::camera::grasp_pose`]).
//! - [`error`]: [`ApiError`], a status, the field at fault and a message.
//!
//! It runs no network and speaks no protocol: the HTTP server, the ROS 2 transport and
//! the network worker are the front doors' own.

pub mod answer;
pub mod decode;
pub mod error;
pub mod request;

pub use decode::ImageLimits;
pub use error::ApiError;
pub use request::{
    DetectRequest, DetectResponse, DetectedObject, ModelInfo, Parsed, PoseAnswer, PoseResponse,
    TimingsMs,
};
