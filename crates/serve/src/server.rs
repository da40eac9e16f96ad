//! The HTTP server: configuration and limits, the routes, the detection handler, start and
//! graceful shutdown. Under the routes, [`conn`] reads and checks each connection's request
//! heads and [`body`] reads the bodies (deadlines, sizes, budgets; README "Reliability").

mod body;
mod conn;

use crate::api::{
    DetectResponse, DetectedObject, MAX_POSE_GRASPS, ModelInfo, Parsed, PoseAnswer, PoseResponse,
    Raw, RawFields, TimingsMs,
};
use crate::metrics::{self, Metrics};
use crate::worker::{self, Job};
use crate::{ApiError, ServeError, decode};
use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::{DefaultBodyLimit, FromRequest, Multipart, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::{self as mw, Next};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use mtgrasp_data::DepthImage;
use mtgrasp_geometry::BBox;
use mtgrasp_geometry::camera::{DepthView, grasp_pose};
use mtgrasp_model::{InputTransform, ModelConfig, prepare_chw};
use mtgrasp_scene::{ConfidentView, PostprocessConfig, Scene, Target, plan_pick};
use serde_json::json;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};

/// The server's limits (each a `mtgrasp serve` flag).
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Largest request body, bytes (413 beyond it). Default 32 MiB.
    pub max_body_bytes: usize,
    /// Largest image side, pixels, read from the header before decoding (413 beyond it).
    /// Default 4096.
    pub max_image_side: u32,
    /// Largest image area, pixels (413 beyond it). Default 16 Mi.
    pub max_pixels: u64,
    /// Detection requests admitted at once (decoding, queued or in the network); one
    /// more gets 503 with `Retry-After`. Default 8.
    pub max_queue: usize,
    /// Longest a detection request may take once its body is read (504 beyond it).
    /// Default 30 s.
    pub timeout: Duration,
    /// Longest wait for a request head (request line and header fields) once the
    /// connection is open or the previous answer was sent: 408 beyond it (an idle
    /// connection between requests is closed). Default 10 s.
    pub header_timeout: Duration,
    /// Longest a request body may take to arrive, counted from its head: 408 beyond it,
    /// and the connection closes. Default 30 s.
    pub body_timeout: Duration,
    /// Connections open at once; one more is answered 503 with `Retry-After` and closed.
    /// Default 256.
    pub max_connections: usize,
    /// Request bodies buffered at once across all connections, bytes (a declared length is
    /// reserved whole before the body is read): a body that does not fit is answered 503
    /// with `Retry-After`. At least `max_body_bytes`. Default 256 MiB.
    pub max_buffered_bytes: u64,
    /// On shutdown, how long connections still receiving a request or waiting for its
    /// answer are given before they are dropped. Default 10 s.
    pub shutdown_grace: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_body_bytes: 32 << 20,
            max_image_side: 4096,
            max_pixels: 16 << 20,
            max_queue: 8,
            timeout: Duration::from_secs(30),
            header_timeout: Duration::from_secs(10),
            body_timeout: Duration::from_secs(30),
            max_connections: 256,
            max_buffered_bytes: 256 << 20,
            shutdown_grace: Duration::from_secs(10),
        }
    }
}

/// Everything `mtgrasp serve` needs.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// A weights file, a checkpoint folder or a run folder.
    pub weights: PathBuf,
    /// Where to listen (loopback by default; port 0 picks a free one).
    pub addr: SocketAddr,
    /// burn backend name (`flex`, `cuda`, `wgpu`).
    pub device: String,
    /// The engine of the forward pass (burn on `device`, or ONNX Runtime).
    pub backend: mtgrasp_infer::Backend,
    /// The network's post-processing.
    pub postprocess: PostprocessConfig,
    /// Requests per forward pass, at most (default 4: on 2 CPU cores the demo network
    /// serves about 17 % more requests per second with it, README "Run it next to a robot").
    pub max_batch: usize,
    /// The limits.
    pub limits: Limits,
    /// Stop on SIGTERM / Ctrl-C (the command line); tests stop through the handle.
    pub handle_signals: bool,
}

impl ServeConfig {
    /// A configuration with the defaults, on `127.0.0.1:8080`.
    pub fn new(weights: impl Into<PathBuf>) -> Self {
        Self {
            weights: weights.into(),
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            device: "flex".into(),
            backend: mtgrasp_infer::Backend::Burn,
            postprocess: PostprocessConfig::default(),
            max_batch: 4,
            limits: Limits::default(),
            handle_signals: false,
        }
    }

    fn validate(&self) -> Result<(), ServeError> {
        let l = &self.limits;
        if self.max_batch == 0 || self.max_batch > 64 {
            return Err(ServeError::Config("--max-batch must be in 1..=64".into()));
        }
        if l.max_queue == 0 || l.max_queue > 4096 {
            return Err(ServeError::Config("--max-queue must be in 1..=4096".into()));
        }
        if l.max_body_bytes < 1024 {
            return Err(ServeError::Config(
                "--max-body must be at least 1 KiB".into(),
            ));
        }
        if l.max_image_side == 0 || l.max_pixels == 0 {
            return Err(ServeError::Config("image limits must be positive".into()));
        }
        let hour = Duration::from_secs(3600);
        for (flag, d) in [
            ("--timeout", l.timeout),
            ("--header-timeout", l.header_timeout),
            ("--body-timeout", l.body_timeout),
            ("--shutdown-grace", l.shutdown_grace),
        ] {
            if d.is_zero() || d > hour {
                return Err(ServeError::Config(format!(
                    "{flag} must be positive and at most 3600 s"
                )));
            }
        }
        if l.max_connections == 0 || l.max_connections > 65_536 {
            return Err(ServeError::Config(
                "--max-connections must be in 1..=65536".into(),
            ));
        }
        if l.max_buffered_bytes < l.max_body_bytes as u64 || l.max_buffered_bytes > 1 << 40 {
            return Err(ServeError::Config(
                "--max-buffered-bytes must be at least --max-body and at most 1 TiB".into(),
            ));
        }
        self.postprocess
            .validate()
            .map_err(|e| ServeError::Config(e.to_string()))
    }
}

struct AppState {
    jobs: mpsc::Sender<Job>,
    config: ModelConfig,
    info: ModelInfo,
    limits: Limits,
    metrics: Arc<Metrics>,
    admitted: AtomicU64,
    budget: body::Budget,
}

/// A running server: its address, and how to stop it.
pub struct RunningServer {
    addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
    thread: Option<JoinHandle<Result<(), ServeError>>>,
}

impl RunningServer {
    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://ADDR`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Stops accepting connections, finishes the requests in flight (those still running
    /// after [`Limits::shutdown_grace`], such as a client still sending its body, are
    /// dropped), stops the network worker and returns.
    pub fn shutdown(mut self) -> Result<(), ServeError> {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        self.join()
    }

    /// Waits until the server stops (on SIGTERM or Ctrl-C with
    /// [`ServeConfig::handle_signals`]).
    pub fn wait(mut self) -> Result<(), ServeError> {
        self.join()
    }

    fn join(&mut self) -> Result<(), ServeError> {
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| ServeError::Io("the server thread panicked".into()))?,
            None => Ok(()),
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let _ = self.join();
    }
}

/// Loads the network, binds the address and serves on background threads; returns once
/// the server accepts connections.
pub fn start(cfg: ServeConfig) -> Result<RunningServer, ServeError> {
    cfg.validate()?;
    let listener = std::net::TcpListener::bind(cfg.addr).map_err(|e| ServeError::Bind {
        addr: cfg.addr.to_string(),
        message: e.to_string(),
    })?;
    let addr = listener
        .local_addr()
        .map_err(|e| ServeError::Io(e.to_string()))?;
    listener
        .set_nonblocking(true)
        .map_err(|e| ServeError::Io(e.to_string()))?;
    let w = worker::spawn(
        &cfg.weights,
        &cfg.device,
        cfg.backend,
        cfg.postprocess.clone(),
        cfg.max_batch,
        cfg.limits.max_queue,
    )?;
    let info = ModelInfo {
        weights: w.weights.display().to_string(),
        backend: match cfg.backend {
            mtgrasp_infer::Backend::Burn => cfg.device.clone(),
            mtgrasp_infer::Backend::Ort { .. } => "ort (ONNX Runtime, CPU)".to_string(),
        },
        classes: w.config.classes.clone(),
        input_size: w.config.input.size,
        input_mode: format!("{:?}", w.config.input.mode),
        needs_depth: w.config.input.mode.needs_depth(),
        max_batch: cfg.max_batch,
        config: serde_json::to_value(&w.config).unwrap_or_default(),
        postprocess: serde_json::to_value(&cfg.postprocess).unwrap_or_default(),
        limits: json!({
            "max_body_bytes": cfg.limits.max_body_bytes,
            "max_image_side": cfg.limits.max_image_side,
            "max_pixels": cfg.limits.max_pixels,
            "max_queue": cfg.limits.max_queue,
            "timeout_s": cfg.limits.timeout.as_secs_f64(),
            "header_timeout_s": cfg.limits.header_timeout.as_secs_f64(),
            "body_timeout_s": cfg.limits.body_timeout.as_secs_f64(),
            "max_connections": cfg.limits.max_connections,
            "max_buffered_bytes": cfg.limits.max_buffered_bytes,
            "shutdown_grace_s": cfg.limits.shutdown_grace.as_secs_f64(),
        }),
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    let state = Arc::new(AppState {
        jobs: w.jobs,
        config: w.config,
        info,
        limits: cfg.limits.clone(),
        metrics: Arc::new(Metrics::default()),
        admitted: AtomicU64::new(0),
        budget: body::Budget::new(cfg.limits.max_buffered_bytes),
    });
    let worker_thread = w.thread;
    let (stop_tx, stop_rx) = oneshot::channel::<()>();
    let signals = cfg.handle_signals;
    let thread = std::thread::Builder::new()
        .name("mtgrasp-serve".into())
        .spawn(move || -> Result<(), ServeError> {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .map_err(|e| ServeError::Io(e.to_string()))?;
            let res = rt.block_on(async move {
                let listener = tokio::net::TcpListener::from_std(listener)
                    .map_err(|e| ServeError::Io(e.to_string()))?;
                let (limits, metrics) = (state.limits.clone(), state.metrics.clone());
                let app = router(state);
                conn::serve(
                    listener,
                    app,
                    limits,
                    metrics,
                    stop_signal(stop_rx, signals),
                )
                .await;
                Ok(())
            });
            // Every handle on the queue is gone with the runtime: the worker ends.
            rt.shutdown_timeout(Duration::from_secs(5));
            let _ = worker_thread.join();
            res
        })
        .map_err(|e| ServeError::Io(e.to_string()))?;
    Ok(RunningServer {
        addr,
        stop: Some(stop_tx),
        thread: Some(thread),
    })
}

async fn stop_signal(stop: oneshot::Receiver<()>, signals: bool) {
    if !signals {
        let _ = stop.await;
        return;
    }
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = stop => {}
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            Err(_) => {
                tokio::select! {
                    _ = stop => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        tokio::select! {
            _ = stop => {}
            _ = tokio::signal::ctrl_c() => {}
        }
    }
}

fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/", get(viewer))
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics_text))
        .route("/openapi.json", get(openapi))
        .route("/v1/model", get(model))
        .route("/v1/detect", post(detect))
        .route("/v1/pose", post(pose))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(state.limits.max_body_bytes))
        .layer(mw::from_fn_with_state(state.clone(), body::buffer))
        .layer(mw::from_fn_with_state(state.clone(), track))
        .with_state(state)
}

async fn track(State(st): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let route = metrics::route(req.uri().path());
    let t = Instant::now();
    let r = next.run(req).await;
    st.metrics.record(route, r.status().as_u16(), t.elapsed());
    r
}

async fn viewer() -> Html<&'static str> {
    Html(include_str!("viewer.html"))
}

async fn healthz() -> Response {
    axum::Json(json!({"status": "ok"})).into_response()
}

async fn model(State(st): State<Arc<AppState>>) -> Response {
    axum::Json(st.info.clone()).into_response()
}

async fn metrics_text(State(st): State<Arc<AppState>>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        st.metrics.render(),
    )
        .into_response()
}

async fn openapi() -> Response {
    axum::Json(crate::openapi::document()).into_response()
}

async fn not_found() -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        None,
        "no such route; see /openapi.json",
    )
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        None,
        "method not allowed on this route; see /openapi.json",
    )
}

/// Decrements the admission counter when a request is done, however it ends.
struct Admission<'a>(&'a AppState);

impl Drop for Admission<'_> {
    fn drop(&mut self) {
        self.0.admitted.fetch_sub(1, Ordering::AcqRel);
        self.0.metrics.in_flight.fetch_sub(1, Ordering::Relaxed);
    }
}

fn too_large(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        Some("body"),
        format!("the request body is larger than {limit} bytes (--max-body)"),
    )
}

async fn detect(State(st): State<Arc<AppState>>, req: Request) -> Result<Response, ApiError> {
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
async fn pose(State(st): State<Arc<AppState>>, req: Request) -> Result<Response, ApiError> {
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

/// A request's images, decoded within the limits: colour, depth in metres, and notes.
struct DecodedFrame {
    rgb: mtgrasp_data::image_io::RgbImage,
    depth: Option<DepthImage>,
    notes: Vec<String>,
}

fn decode_frame(p: &Parsed, limits: &Limits) -> Result<DecodedFrame, ApiError> {
    let (rgb, note) = decode::colour(&p.image, limits.max_image_side, limits.max_pixels)?;
    // decoded to its end: a cut JPEG, or one whose header claims more than its data holds,
    // is refused (the decoder would fill the rest with grey)
    mtgrasp_data::image_io::check_complete(&p.image).map_err(|e| ApiError::field("image", e))?;
    let mut notes: Vec<String> = note.into_iter().collect();
    let (width, height) = rgb.dimensions();
    p.check_intrinsics_for(width, height)?;
    let depth = match &p.depth {
        None => None,
        Some(b) => {
            let d = decode::depth(b, p.depth_scale, limits.max_image_side, limits.max_pixels)?;
            if (d.width, d.height) != (width, height) {
                return Err(ApiError::field(
                    "depth",
                    format!(
                        "the depth image is {}x{}, the colour image {width}x{height}: they must match",
                        d.width, d.height
                    ),
                ));
            }
            Some(d)
        }
    };
    if p.depth.is_none() && p.depth_scale.is_some() {
        notes.push("depth_scale ignored: no depth image".into());
    }
    Ok(DecodedFrame { rgb, depth, notes })
}

/// Checks a JSON `POST /v1/detect` body as the server does before the network runs: the
/// fields and their values, then the images (sizes read from the headers and checked
/// against `limits`, then decoded). Returns the colour image's width and height. Used by
/// the fuzz target of request bodies, and by a client that wants to check a request
/// without a server.
pub fn check_json_request(body: &[u8], limits: &Limits) -> Result<(u32, u32), ApiError> {
    let parsed = RawFields::from_json(body)?.parse()?;
    Ok(decode_frame(&parsed, limits)?.rgb.dimensions())
}

fn prepare(p: &Parsed, cfg: &ModelConfig, limits: &Limits) -> Result<Prepared, ApiError> {
    let t = Instant::now();
    let DecodedFrame { rgb, depth, notes } = decode_frame(p, limits)?;
    let (width, height) = rgb.dimensions();
    let mode = cfg.input.mode;
    let net_depth = match (&depth, mode.needs_depth()) {
        (None, true) => {
            return Err(ApiError::field(
                "depth",
                format!("missing: the network takes {mode:?} input and needs a depth image"),
            ));
        }
        (d, true) => d.as_ref(),
        (_, false) => None,
    };
    let transform = InputTransform::for_frame(&rgb, depth.as_ref(), cfg);
    let input = prepare_chw(&rgb, net_depth, &transform, cfg)
        .map_err(|e| ApiError::field("image", e.to_string()))?;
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
    if let Some(Target::Class(c)) = &parsed.target {
        let c = c.trim().to_lowercase();
        if !st.config.classes.iter().any(|k| k.to_lowercase() == c) {
            return Err(ApiError::field(
                "target",
                format!(
                    "unknown class {}; the network knows: {}",
                    crate::error::quote(&c),
                    st.config.classes.join(", ")
                ),
            ));
        }
    }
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
    let mut answer = tokio::task::spawn_blocking(move || {
        answer(&p3, &scene, depth.as_ref(), width, height, notes)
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

fn ms(d: Duration) -> f64 {
    (d.as_secs_f64() * 1e6).round() / 1e3
}

/// The answer for one frame: the confident view, the plan, the poses.
fn answer(
    p: &Parsed,
    scene: &Scene,
    depth: Option<&DepthImage>,
    width: u32,
    height: u32,
    mut notes: Vec<String>,
) -> Result<DetectResponse, ApiError> {
    let view = ConfidentView::new(scene, p.min_score)
        .map_err(|e| ApiError::field("min_score", e.to_string()))?;
    let record = view.scene.to_record(&p.image_id);
    let plan = match &p.target {
        None => None,
        Some(t) => {
            let last = p.last_seen.map(|[a, b, c, d]| BBox::new(a, b, c, d));
            Some(
                plan_pick(&view.scene, &p.image_id, t, last.as_ref())
                    .map_err(|e| ApiError::field("target", e.to_string()))?,
            )
        }
    };
    let depth_cfg = p.depth_config();
    let posing = match (depth, &p.intrinsics) {
        (Some(d), Some(k)) => Some((d, k)),
        (Some(_), None) => {
            notes.push("no poses: depth given without the intrinsics fx, fy, cx, cy".into());
            None
        }
        (None, Some(_)) => {
            notes.push("no poses: intrinsics given without a depth image".into());
            None
        }
        (None, None) => None,
    };
    if p.camera_to_robot.is_some() && posing.is_none() {
        notes.push("camera_to_robot unused: robot-frame poses need depth and intrinsics".into());
    }
    let objects = record
        .objects
        .iter()
        .zip(&view.scene.objects)
        .enumerate()
        .map(|(index, (object, so))| {
            let (mut pose, mut pose_error) = (None, None);
            if let (Some((d, k)), Some(g)) = (posing, &so.grasp) {
                let dv = DepthView {
                    width: d.width as usize,
                    height: d.height as usize,
                    data: &d.data,
                };
                match g
                    .rect()
                    .and_then(|r| grasp_pose(&r, &dv, k, &depth_cfg, p.camera_to_robot.as_ref()))
                {
                    Ok(g) => pose = Some(g),
                    Err(e) => pose_error = Some(e.to_string()),
                }
            }
            let fits_gripper = match (&pose, p.gripper_width_mm) {
                (Some(g), Some(w)) => Some(g.opening_m * 1000.0 <= w),
                _ => None,
            };
            DetectedObject {
                index,
                object: object.clone(),
                pose,
                pose_error,
                fits_gripper,
            }
        })
        .collect();
    Ok(DetectResponse {
        image: p.image_id.clone(),
        width,
        height,
        min_score: p.min_score,
        objects,
        relations: record.relations,
        grasps: record.grasps,
        plan,
        batch_size: 1,
        timings_ms: TimingsMs::default(),
        notes,
    })
}
