//! `mtgrasp serve`: the robot service. It parses the flags and starts
//! `mtgrasp_serve`; the server is in that crate.

use clap::Args;
use mtgrasp_serve::{Limits, ServeConfig};
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Arguments of `mtgrasp serve`.
#[derive(Args)]
pub struct ServeArgs {
    /// Weights: a `.safetensors` file, a checkpoint folder, or a training output folder.
    /// Left out, the built-in multi-task model `models/vmrd-sim` (piles, colour input).
    #[arg(long, value_name = "DIR_OR_FILE")]
    pub weights: Option<PathBuf>,
    /// Address to listen on (loopback by default; port 0 picks a free port, printed).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// burn backend: flex (CPU), or in a GPU build cuda, cuda:N, wgpu,
    /// wgpu:N, wgpu:cpu (README, section GPU).
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Forward-pass engine: burn (on --device) or ort (ONNX Runtime on the CPU: needs the
    /// `ort` build feature and the library, see the README).
    #[arg(long, default_value = "burn")]
    pub backend: mtgrasp_infer::Backend,
    /// Requests run together in one forward pass, at most.
    #[arg(long, default_value_t = 4)]
    pub max_batch: usize,
    /// Largest request body in bytes (413 beyond it).
    #[arg(long, default_value_t = Limits::default().max_body_bytes)]
    pub max_body: usize,
    /// Largest image side in pixels, read from the header before decoding (413 beyond).
    #[arg(long, default_value_t = Limits::default().max_image_side)]
    pub max_image_side: u32,
    /// Largest image area in pixels (413 beyond it).
    #[arg(long, default_value_t = Limits::default().max_pixels)]
    pub max_pixels: u64,
    /// Detection requests admitted at once; one more gets 503 with Retry-After.
    #[arg(long, default_value_t = Limits::default().max_queue)]
    pub max_queue: usize,
    /// Per-request timeout in seconds (504 beyond it).
    #[arg(value_parser = crate::cmd::number_f64, long, default_value_t = Limits::default().timeout.as_secs_f64())]
    pub timeout: f64,
    /// Seconds a client has to send a request head (request line and headers) after
    /// connecting or after the previous answer: 408 beyond it (an idle connection between
    /// requests is closed).
    #[arg(value_parser = crate::cmd::number_f64, long, default_value_t = Limits::default().header_timeout.as_secs_f64())]
    pub header_timeout: f64,
    /// Seconds a client has to send a request body, from its head: 408 beyond it.
    #[arg(value_parser = crate::cmd::number_f64, long, default_value_t = Limits::default().body_timeout.as_secs_f64())]
    pub body_timeout: f64,
    /// Connections open at once; one more is answered 503 with Retry-After.
    #[arg(long, default_value_t = Limits::default().max_connections)]
    pub max_connections: usize,
    /// Bytes of request bodies buffered at once across all connections (at least
    /// --max-body); a body that does not fit is answered 503 with Retry-After.
    #[arg(long, default_value_t = Limits::default().max_buffered_bytes)]
    pub max_buffered_bytes: u64,
    /// Seconds given on SIGTERM to requests still arriving or being answered before
    /// their connections are dropped.
    #[arg(value_parser = crate::cmd::number_f64, long, default_value_t = Limits::default().shutdown_grace.as_secs_f64())]
    pub shutdown_grace: f64,
    /// Post-processing thresholds (the answer / pictures show what scores above
    /// min_score among what they keep).
    #[command(flatten)]
    pub thresholds: super::ScoreThresholds,
}

/// Runs `mtgrasp serve` until SIGTERM or Ctrl-C (requests in flight are finished within
/// --shutdown-grace, then dropped).
pub fn run(a: ServeArgs) -> anyhow::Result<ExitCode> {
    let seconds = |flag: &str, s: f64| -> anyhow::Result<Duration> {
        if !(s.is_finite() && s > 0.0 && s <= 3600.0) {
            anyhow::bail!("{flag} must be a positive number of seconds, at most 3600");
        }
        Ok(Duration::from_secs_f64(s))
    };
    let timeout = seconds("--timeout", a.timeout)?;
    let header_timeout = seconds("--header-timeout", a.header_timeout)?;
    let body_timeout = seconds("--body-timeout", a.body_timeout)?;
    let shutdown_grace = seconds("--shutdown-grace", a.shutdown_grace)?;
    let weights =
        crate::cmd::weights_or_builtin(a.weights, mtgrasp_infer::BuiltinModel::VmrdSim, None)?;
    let postprocess = a.thresholds.postprocess();
    let cfg = ServeConfig {
        addr: a.addr,
        device: a.device,
        backend: a.backend,
        postprocess,
        max_batch: a.max_batch,
        limits: Limits {
            max_body_bytes: a.max_body,
            max_image_side: a.max_image_side,
            max_pixels: a.max_pixels,
            max_queue: a.max_queue,
            timeout,
            header_timeout,
            body_timeout,
            max_connections: a.max_connections,
            max_buffered_bytes: a.max_buffered_bytes,
            shutdown_grace,
        },
        handle_signals: true,
        ..ServeConfig::new(weights)
    };
    let server = mtgrasp_serve::start(cfg)?;
    println!("listening on {}", server.url());
    let _ = std::io::stdout().flush();
    server.wait()?;
    println!("stopped");
    Ok(ExitCode::SUCCESS)
}
