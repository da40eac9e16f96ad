//! The mtgrasp robot service, and nothing else: a long-lived HTTP server (axum + tokio)
//! that loads a trained network once and answers RGB-D frames with the objects, their
//! "lies on" relations, the pick plan for a target and, for each object's paired grasp,
//! the image rectangle and the metric 6-DoF gripper pose in the camera frame and the
//! robot's base frame (`mtgrasp serve`).
//!
//! It leaves inference to `mtgrasp-infer`, post-processing and planning to
//! `mtgrasp-scene`, the pixel-to-pose function to [`mtgrasp_geometry::camera::grasp_pose`],
//! image decoding to `mtgrasp-data`, and the request fields, their checks and the answer's
//! shape to `mtgrasp-api` (shared with the ROS 2 node); it never links training code.
//!
//! # Endpoints
//! - `POST /v1/detect`: JSON (images base64) or `multipart/form-data` ([`api`]).
//! - `GET /healthz`, `GET /v1/model`, `GET /metrics` (Prometheus text),
//!   `GET /openapi.json` (OpenAPI 3.0, [`openapi`]), `GET /` (the viewer page).
//!
//! # Decisions
//! - Inference is CPU-bound, so it runs on one dedicated worker thread that owns the
//!   network, never on the async runtime; decoding and input preparation run on tokio's
//!   blocking pool. Admission is a bounded counter ([`Limits::max_queue`]): a request
//!   beyond it gets 503 with `Retry-After`, so memory stays bounded.
//! - The worker takes up to [`ServeConfig::max_batch`] waiting requests into one forward
//!   pass (default 4: on a 2-core CPU it serves the demo network about 17 % more
//!   requests per second at the same p99 latency; see the README's numbers).
//! - Every bad input is a 4xx with `{"error": {"status", "field", "message"}}`; image
//!   sizes are read from the headers and checked before anything is decoded.
//! - Frames and units are those of [`mtgrasp_geometry::camera`] (OpenCV camera frame,
//!   metres, `camera_to_robot` = the camera's pose in the robot base frame).

/// The wire format of the requests and answers (`mtgrasp_api::request`).
pub use mtgrasp_api::request as api;
pub mod client;
mod error;
mod metrics;
pub mod openapi;
mod server;
mod worker;

pub use api::{
    DetectRequest, DetectResponse, DetectedObject, ModelInfo, PoseAnswer, PoseResponse, TimingsMs,
};
pub use client::{Client, ClientError, HttpResponse};
pub use error::{ApiError, ServeError};
pub use server::{Limits, RunningServer, ServeConfig, check_json_request, start};
