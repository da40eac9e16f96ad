//! The HTTP server: configuration and limits, the routes, the detection handler, start and
//! graceful shutdown. Under the routes, [`conn`] reads and checks each connection's request
//! heads and [`body`] reads the bodies (deadlines, sizes, budgets; README "Reliability");
//! the routes' handlers are in [`handlers`].

mod body;
mod conn;
mod handlers;

pub use handlers::check_json_request;
use handlers::{
    detect, healthz, method_not_allowed, metrics_text, model, not_found, openapi, pose, too_large,
    viewer,
};

use crate::ServeError;
use crate::api::ModelInfo;
use crate::metrics::{self, Metrics};
use crate::worker::{self, Job};
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::middleware::{self as mw, Next};
use axum::response::Response;
use axum::routing::{get, post};
use mtgrasp_model::ModelConfig;
use mtgrasp_scene::PostprocessConfig;
use serde_json::json;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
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

impl Limits {
    /// The image limits, as `mtgrasp-api`'s decoding takes them.
    pub fn image(&self) -> mtgrasp_api::ImageLimits {
        mtgrasp_api::ImageLimits {
            max_image_side: self.max_image_side,
            max_pixels: self.max_pixels,
        }
    }
}

impl Default for Limits {
    fn default() -> Self {
        let image = mtgrasp_api::ImageLimits::default();
        Self {
            max_body_bytes: 32 << 20,
            max_image_side: image.max_image_side,
            max_pixels: image.max_pixels,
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
    /// The answers' gates when a request leaves `min_score` out.
    gates: mtgrasp_api::answer::Gates,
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
        gates: w.gates,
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
