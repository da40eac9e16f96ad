//! `mtgrasp ros2`: the network as a ROS 2 node, in pure Rust and without a ROS install
//! (`ros2-client` on RustDDS). It subscribes to a camera driver's colour and depth images
//! and calibration, pairs them by stamp, runs the network and publishes the paired
//! grasps' poses, the plan's next pick and the full answer of `POST /v1/detect` as JSON.
//!
//! It is the second front door onto `mtgrasp-infer` beside `mtgrasp-serve`, and shares
//! with it, through `mtgrasp-api`, the request's checks, the image limits and the answer
//! (built by the same function); it does not depend on the HTTP service.
//!
//! - [`msg`]: the standard ROS 2 messages as serde structs (CDR on the wire).
//! - [`frame`]: a message's pixels, depth and intrinsics, sizes checked before anything is
//!   allocated.
//! - [`pairing`]: approximate-time pairing of colour and depth, bounded queues.
//! - [`params`]: the parameters file.
//! - [`process`]: a frame to the request, the network input, the answer and the messages.
//! - `node` (feature `dds`): the DDS participant, QoS, the pairing loop, the network
//!   thread with its one-frame slot (latest-frame policy), clean shutdown.
//!
//! Everything but `node` builds without the DDS stack, so that the `mtgrasp` binary can
//! leave it out (the cli's feature `ros2`).

pub mod frame;
pub mod msg;
#[cfg(feature = "dds")]
pub mod node;
pub mod pairing;
pub mod params;
pub mod process;

pub use params::Params;

use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Everything `mtgrasp ros2` needs.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// A weights file, a checkpoint folder or a run folder.
    pub weights: PathBuf,
    /// burn backend name (`flex`, `cuda`, `wgpu`).
    pub device: String,
    /// The engine of the forward pass.
    pub backend: mtgrasp_infer::Backend,
    /// The network's post-processing.
    pub postprocess: mtgrasp_scene::PostprocessConfig,
    /// The parameters file's content.
    pub params: Params,
    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// The local addresses DDS may use for discovery and data (multicast joins, sends and
    /// the locators announced); empty: every interface, the DDS default.
    pub interfaces: Vec<IpAddr>,
    /// The node's name (`/mtgrasp`).
    pub node_name: String,
}

/// Runs the node until `stop` is set ([`node::run`]); without the feature `dds`, an error
/// saying so.
pub fn run_node(cfg: NodeConfig, stop: Arc<AtomicBool>) -> Result<(), Ros2Error> {
    #[cfg(feature = "dds")]
    {
        node::run(cfg, stop)
    }
    #[cfg(not(feature = "dds"))]
    {
        let _ = (cfg, stop);
        Err(Ros2Error::Config(
            "built without the DDS transport (feature `dds` of mtgrasp-ros2; the cli's feature `ros2`)".into(),
        ))
    }
}

/// What stops the node.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// The network could not be loaded.
    #[error("cannot load the network: {0}")]
    Load(String),
    /// A parameter or a name out of range.
    #[error("{0}")]
    Config(String),
    /// The DDS participant, a topic, a reader or a writer could not be made.
    #[error("DDS: {0}")]
    Dds(String),
    /// A thread or the poll loop failed.
    #[error("{0}")]
    Io(String),
}

/// Whether this build holds the DDS transport (feature `dds`).
pub const HAS_DDS: bool = cfg!(feature = "dds");

/// One log line of the node on stderr, `mtgrasp ros2: ...`.
pub fn log(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "mtgrasp ros2: {line}");
}

/// A flag set on SIGINT (Ctrl-C) or SIGTERM, for [`run`] to stop on; the signals are
/// watched on a thread of their own.
#[cfg(feature = "dds")]
pub fn stop_on_signals() -> Result<Arc<AtomicBool>, Ros2Error> {
    use std::sync::atomic::Ordering;
    let stop = Arc::new(AtomicBool::new(false));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .build()
        .map_err(|e| Ros2Error::Io(format!("signals: {e}")))?;
    // The handlers are registered before this returns, so that a signal right after is seen.
    let mut term = rt
        .block_on(async {
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        })
        .map_err(|e| Ros2Error::Io(format!("SIGTERM: {e}")))?;
    let mut int = rt
        .block_on(async {
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt())
        })
        .map_err(|e| Ros2Error::Io(format!("SIGINT: {e}")))?;
    let flag = stop.clone();
    std::thread::Builder::new()
        .name("mtgrasp-signals".into())
        .spawn(move || {
            let name = rt.block_on(async {
                tokio::select! {
                    _ = term.recv() => "SIGTERM",
                    _ = int.recv() => "SIGINT",
                }
            });
            log(&format!("{name}: stopping"));
            flag.store(true, Ordering::Release);
        })
        .map_err(|e| Ros2Error::Io(format!("signals: {e}")))?;
    Ok(stop)
}

/// Without the DDS transport there are no signals to watch: a flag never set.
#[cfg(not(feature = "dds"))]
pub fn stop_on_signals() -> Result<Arc<AtomicBool>, Ros2Error> {
    Ok(Arc::new(AtomicBool::new(false)))
}
