//! `mtgrasp ros2`: the network as a ROS 2 node. It parses the flags and the parameters
//! file and runs `mtgrasp_ros2`; the node is in that crate.

use clap::Args;
use mtgrasp_ros2::Params;
use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `mtgrasp ros2`.
#[derive(Args)]
pub struct Ros2Args {
    /// Weights: a `.safetensors` file, a checkpoint folder, or a training output folder.
    /// Left out, the built-in multi-task model `models/vmrd-sim` (piles, colour input).
    #[arg(long, value_name = "DIR_OR_FILE")]
    pub weights: Option<PathBuf>,
    /// The parameters file (YAML, ROS 2 layout: target, frame_id, camera_to_robot,
    /// topics, limits; README "ROS 2"). Left out, the defaults (realsense2_camera topics).
    #[arg(long, value_name = "FILE.yaml")]
    pub params: Option<PathBuf>,
    /// burn backend: flex (CPU), or in a GPU build cuda, cuda:N, wgpu,
    /// wgpu:N, wgpu:cpu (README, section GPU).
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Forward-pass engine: burn (on --device) or ort (ONNX Runtime on the CPU: needs the
    /// `ort` build feature and the library, see the README).
    #[arg(long, default_value = "burn")]
    pub backend: mtgrasp_infer::Backend,
    /// DDS domain; left out, ROS_DOMAIN_ID, else 0.
    #[arg(long)]
    pub domain_id: Option<u16>,
    /// A local address DDS may use (multicast, sends, announced locators); repeat for
    /// several. Left out, every interface (the DDS default); 127.0.0.1 keeps the node on
    /// this machine.
    #[arg(long = "interface", value_name = "IP")]
    pub interfaces: Vec<IpAddr>,
    /// The node's name.
    #[arg(long, default_value = "mtgrasp")]
    pub node_name: String,
    /// Post-processing thresholds (the answer shows what scores above min_score among
    /// what they keep).
    #[command(flatten)]
    pub thresholds: super::ScoreThresholds,
}

/// The DDS domain: the flag, else `ROS_DOMAIN_ID` (0 to 232, as ROS 2 takes it), else 0.
fn domain_id(flag: Option<u16>) -> anyhow::Result<u16> {
    let d = match flag {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => v
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("ROS_DOMAIN_ID={v:?} is not a domain number"))?,
            _ => 0,
        },
    };
    if d > 232 {
        anyhow::bail!("the DDS domain must be in 0..=232, got {d}");
    }
    Ok(d)
}

/// Runs `mtgrasp ros2` until SIGINT or SIGTERM.
pub fn run(a: Ros2Args) -> anyhow::Result<ExitCode> {
    if !mtgrasp_ros2::HAS_DDS {
        anyhow::bail!(
            "this mtgrasp was built without the ROS 2 node: build it with `--features ros2`"
        );
    }
    let params = match &a.params {
        Some(p) => Params::load(p).map_err(anyhow::Error::msg)?,
        None => Params::default(),
    };
    let domain_id = domain_id(a.domain_id)?;
    let weights =
        crate::cmd::weights_or_builtin(a.weights, mtgrasp_infer::BuiltinModel::VmrdSim, None)?;
    let cfg = mtgrasp_ros2::NodeConfig {
        weights,
        device: a.device,
        backend: a.backend,
        postprocess: a.thresholds.postprocess(),
        params,
        domain_id,
        interfaces: a.interfaces,
        node_name: a.node_name,
    };
    let stop = mtgrasp_ros2::stop_on_signals()?;
    mtgrasp_ros2::run_node(cfg, stop)?;
    println!("stopped");
    Ok(ExitCode::SUCCESS)
}
