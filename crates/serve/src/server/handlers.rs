//! The routes' handlers: the small read-only routes, `POST /v1/detect` (fields, images,
//! admission, the network, the answer with its poses) and `POST /v1/pose`. Their bodies come
//! whole from [`super::body`].

use super::{AppState, Limits};
use crate::ApiError;
use crate::api::{
    DetectResponse, MAX_POSE_GRASPS, Parsed, PoseAnswer, PoseResponse, Raw, RawFields, TimingsMs,
};
use crate::error::HttpError;
use crate::worker::Job;
use axum::body::{Body, Bytes};
use axum::extract::{FromRequest, Multipart, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use mtgrasp_api::answer::{answer, check_target_class, ms};
use mtgrasp_api::decode::{self, DecodedFrame, decode_frame, prepare_input};
use mtgrasp_data::DepthImage;
use mtgrasp_geometry::camera::{DepthView, grasp_pose};
use mtgrasp_model::{InputTransform, ModelConfig};
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use tokio::sync::oneshot;

pub(super) async fn viewer() -> Html<&'static str> {
    Html(include_str!("../viewer.html"))
}

pub(super) async fn healthz() -> Response {
    axum::Json(json!({"status": "ok"})).into_response()
}

pub(super) async fn model(State(st): State<Arc<AppState>>) -> Response {
    axum::Json(st.info.clone()).into_response()
}

pub(super) async fn metrics_text(State(st): State<Arc<AppState>>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        st.metrics.render(),
    )
        .into_response()
}

pub(super) async fn openapi() -> Response {
    axum::Json(crate::openapi::document()).into_response()
}

pub(super) async fn not_found() -> HttpError {
    HttpError(ApiError::new(
        StatusCode::NOT_FOUND,
        None,
        "no such route; see /openapi.json",
    ))
}

pub(super) async fn method_not_allowed() -> HttpError {
    HttpError(ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        None,
        "method not allowed on this route; see /openapi.json",
    ))
}

/// Decrements the admission counter when a request is done, however it ends.
struct Admission<'a>(&'a AppState);

impl Drop for Admission<'_> {
    fn drop(&mut self) {
        self.0.admitted.fetch_sub(1, Ordering::AcqRel);
        self.0.metrics.in_flight.fetch_sub(1, Ordering::Relaxed);
    }
}

pub(super) fn too_large(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        Some("body"),
        format!("the request body is larger than {limit} bytes (--max-body)"),
    )
}

pub(super) async fn detect(
    State(st): State<Arc<AppState>>,
    req: Request,
) -> Result<Response, HttpError> {
    detect_inner(st, req).await.map_err(HttpError)
}

async fn detect_inner(st: Arc<AppState>, req: Request) -> Result<Response, ApiError> {
    let t0 = Instant::now();
    let limit = st.limits.max_body_bytes;
    let (parts, body) = req.into_parts();
    let declared = parts
        .headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > limit as u64) {
        return Err(too_large(limit));
    }
    let bytes = axum::body::to_bytes(body, limit).await.map_err(|e| {
        if e.to_string().contains("length limit") {
            too_large(limit)
        } else {
            ApiError::field("body", format!("cannot read the request body: {e}"))
        }
    })?;
    let fields = read_fields(&parts.headers, parts.clone(), bytes).await?;
    let parsed = fields.parse()?;
    // Admission: a bounded number of requests past this point.
    let max = st.limits.max_queue as u64;
    if st
        .admitted
        .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
            (n < max).then_some(n + 1)
        })
        .is_err()
    {
        st.metrics.rejected.fetch_add(1, Ordering::Relaxed);
        let mut e = ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            None,
            format!("busy: {max} detection requests are already queued (--max-queue); retry"),
        );
        e.retry_after = Some(1);
        return Err(e);
    }
    st.metrics.in_flight.fetch_add(1, Ordering::Relaxed);
    let _admission = Admission(&st);
    let timeout = st.limits.timeout;
    match tokio::time::timeout(timeout, run_detect(&st, parsed, t0)).await {
        Ok(r) => r.map(|a| axum::Json(a).into_response()),
        Err(_) => Err(ApiError::new(
            StatusCode::GATEWAY_TIMEOUT,
            None,
            format!(
                "the request took longer than {:.1} s (--timeout)",
                timeout.as_secs_f64()
            ),
        )),
    }
}

/// `POST /v1/pose`: metric gripper poses for grasp rectangles the client already has
/// (from its own detector, or a simulator's ground truth), with the same depth image,
/// intrinsics, transform and conventions as `/v1/detect`. JSON only; no network runs.
pub(super) async fn pose(
    State(st): State<Arc<AppState>>,
    req: Request,
) -> Result<Response, HttpError> {
    pose_inner(st, req).await.map_err(HttpError)
}

async fn pose_inner(st: Arc<AppState>, req: Request) -> Result<Response, ApiError> {
    let limit = st.limits.max_body_bytes;
    let ctype = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !ctype.starts_with("application/json") {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Some("body"),
            "Content-Type must be application/json",
        ));
    }
    let bytes = axum::body::to_bytes(req.into_body(), limit)
        .await
        .map_err(|e| {
            if e.to_string().contains("length limit") {
                too_large(limit)
            } else {
                ApiError::field("body", format!("cannot read the request body: {e}"))
            }
        })?;
    let limits = st.limits.clone();
    tokio::task::spawn_blocking(move || poses_for(&bytes, &limits))
        .await
        .map_err(|_| internal("pose computation failed"))?
        .map(|a| axum::Json(a).into_response())
}

/// Checks a `/v1/pose` body and computes its poses.
fn poses_for(body: &[u8], limits: &Limits) -> Result<PoseResponse, ApiError> {
    let v: serde_json::Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::field("body", format!("not valid JSON: {e}")))?;
    let serde_json::Value::Object(mut map) = v else {
        return Err(ApiError::field("body", "the JSON body must be an object"));
    };
    let grasps = map
        .remove("grasps")
        .ok_or_else(|| ApiError::field("grasps", "missing: a list of rectangles [[x, y] x 4]"))?;
    let serde_json::Value::Array(grasps) = grasps else {
        return Err(ApiError::field(
            "grasps",
            "must be a list of rectangles [[x, y] x 4]",
        ));
    };
    if grasps.len() > MAX_POSE_GRASPS {
        return Err(ApiError::field(
            "grasps",
            format!(
                "at most {MAX_POSE_GRASPS} rectangles a request, got {}",
                grasps.len()
            ),
        ));
    }
    let rects = grasps
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let bad = || {
                ApiError::field(
                    "grasps",
                    format!("rectangle {i} must be [[x, y] x 4] of finite numbers"),
                )
            };
            let corners: [[f64; 2]; 4] = serde_json::from_value(g.clone()).map_err(|_| bad())?;
            if corners.iter().flatten().any(|x| !x.is_finite()) {
                return Err(bad());
            }
            let pts = corners.map(|[x, y]| mtgrasp_geometry::Point::new(x, y));
            mtgrasp_geometry::GraspRect::from_corners(&pts)
                .map_err(|e| ApiError::field("grasps", format!("rectangle {i}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    for unused in ["target", "last_seen", "min_score", "image_id"] {
        if map.contains_key(unused) {
            return Err(ApiError::field(
                unused,
                "not used here: POST /v1/pose plans nothing (POST /v1/detect takes it)",
            ));
        }
    }
    let rest =
        serde_json::to_vec(&serde_json::Value::Object(map)).map_err(|e| internal(e.to_string()))?;
    let p = RawFields::from_json(&rest)?.parse_fields(false)?;
    let depth_bytes = p
        .depth
        .as_ref()
        .ok_or_else(|| ApiError::field("depth", "missing: poses need the depth image"))?;
    let k = p.intrinsics.as_ref().ok_or_else(|| {
        ApiError::field("fx", "missing: poses need the intrinsics fx, fy, cx, cy")
    })?;
    let d = decode::depth(
        depth_bytes,
        p.depth_scale,
        limits.max_image_side,
        limits.max_pixels,
    )?;
    let dv = DepthView {
        width: d.width as usize,
        height: d.height as usize,
        data: &d.data,
    };
    p.check_intrinsics_for(d.width, d.height)?;
    let cfg = p.depth_config();
    let notes = Vec::new();
    let poses = rects
        .iter()
        .map(
            |r| match grasp_pose(r, &dv, k, &cfg, p.camera_to_robot.as_ref()) {
                Ok(g) => PoseAnswer {
                    fits_gripper: p.gripper_width_mm.map(|w| g.opening_m * 1000.0 <= w),
                    pose: Some(g),
                    pose_error: None,
                },
                Err(e) => PoseAnswer {
                    pose: None,
                    pose_error: Some(e.to_string()),
                    fits_gripper: None,
                },
            },
        )
        .collect();
    Ok(PoseResponse { poses, notes })
}

async fn read_fields(
    headers: &HeaderMap,
    parts: axum::http::request::Parts,
    bytes: Bytes,
) -> Result<RawFields, ApiError> {
    let ctype = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ctype.starts_with("application/json") {
        return RawFields::from_json(&bytes);
    }
    if !ctype.starts_with("multipart/form-data") {
        return Err(ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Some("body"),
            "Content-Type must be application/json or multipart/form-data",
        ));
    }
    let req = Request::from_parts(parts, Body::from(bytes));
    let mut mp = Multipart::from_request(req, &())
        .await
        .map_err(|e| ApiError::field("body", format!("bad multipart body: {}", e.body_text())))?;
    let mut out = RawFields::default();
    loop {
        let field = match mp.next_field().await {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => {
                return Err(ApiError::field(
                    "body",
                    format!("bad multipart body: {}", e.body_text()),
                ));
            }
        };
        let name = field
            .name()
            .ok_or_else(|| ApiError::field("body", "a multipart part without a name"))?
            .to_string();
        let data = field.bytes().await.map_err(|e| {
            ApiError::field(&name, format!("cannot read the part: {}", e.body_text()))
        })?;
        let raw = if matches!(name.as_str(), "image" | "depth") {
            Raw::Bytes(data.to_vec())
        } else {
            Raw::Text(
                String::from_utf8(data.to_vec())
                    .map_err(|_| ApiError::field(&name, "must be UTF-8 text"))?,
            )
        };
        out.insert(&name, raw)?;
    }
    Ok(out)
}

/// Decoded and prepared request.
struct Prepared {
    width: u32,
    height: u32,
    depth: Option<DepthImage>,
    input: Vec<f32>,
    transform: InputTransform,
    notes: Vec<String>,
    preprocess: Duration,
}

/// Checks a JSON `POST /v1/detect` body as the server does before the network runs: the
/// fields and their values, then the images (sizes read from the headers and checked
/// against `limits`, then decoded). Returns the colour image's width and height. Used by
/// the fuzz target of request bodies, and by a client that wants to check a request
/// without a server.
pub fn check_json_request(body: &[u8], limits: &Limits) -> Result<(u32, u32), ApiError> {
    let parsed = RawFields::from_json(body)?.parse()?;
    Ok(decode_frame(&parsed, &limits.image())?.rgb.dimensions())
}

fn prepare(p: &Parsed, cfg: &ModelConfig, limits: &Limits) -> Result<Prepared, ApiError> {
    let t = Instant::now();
    let DecodedFrame { rgb, depth, notes } = decode_frame(p, &limits.image())?;
    let (width, height) = rgb.dimensions();
    let (input, transform) = prepare_input(&rgb, depth.as_ref(), cfg)?;
    Ok(Prepared {
        width,
        height,
        depth,
        input,
        transform,
        notes,
        preprocess: t.elapsed(),
    })
}

fn internal(message: impl Into<String>) -> ApiError {
    ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, None, message)
}

async fn run_detect(
    st: &Arc<AppState>,
    parsed: Parsed,
    t0: Instant,
) -> Result<DetectResponse, ApiError> {
    // The target is checked before the network is asked.
    check_target_class(parsed.target.as_ref(), &st.config.classes)?;
    let parsed = Arc::new(parsed);
    let (p2, s2) = (parsed.clone(), st.clone());
    let prepared = tokio::task::spawn_blocking(move || prepare(&p2, &s2.config, &s2.limits))
        .await
        .map_err(|_| internal("input preparation failed"))??;
    let (tx, rx) = oneshot::channel();
    let enqueued = Instant::now();
    let Prepared {
        width,
        height,
        depth,
        input,
        transform,
        notes,
        preprocess,
    } = prepared;
    st.jobs
        .try_send(Job {
            input,
            transform,
            reply: tx,
        })
        .map_err(|_| {
            let mut e = ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                None,
                "busy: the queue is full; retry",
            );
            e.retry_after = Some(1);
            e
        })?;
    let out = rx
        .await
        .map_err(|_| internal("the network worker stopped"))?;
    let scene = out
        .scene
        .map_err(|e| internal(format!("the network failed: {e}")))?;
    st.metrics.network_requests.fetch_add(1, Ordering::Relaxed);
    st.metrics
        .batch_size_sum
        .fetch_add(out.batch as u64, Ordering::Relaxed);
    let queue = out.started.saturating_duration_since(enqueued);
    let t_post = Instant::now();
    let p3 = parsed.clone();
    let gates = st.gates;
    let mut answer = tokio::task::spawn_blocking(move || {
        answer(&p3, &scene, depth.as_ref(), width, height, notes, gates)
    })
    .await
    .map_err(|_| internal("post-processing failed"))??;
    answer.batch_size = out.batch;
    answer.timings_ms = TimingsMs {
        queue: ms(queue),
        preprocess: ms(preprocess),
        network: ms(out.network),
        postprocess: ms(out.postprocess + t_post.elapsed()),
        total: ms(t0.elapsed()),
    };
    Ok(answer)
}
