//! One module per subcommand; each has its clap arguments and a `run` returning the exit
//! code.

pub mod data;
pub mod data_show;
pub mod demo;
pub mod eval;
pub mod plan;
pub mod predict;
pub mod serve;
pub mod sim_bench;
pub mod synth;
pub mod train;

/// Score above which `predict`, `plan` and `draw` show and plan objects and grasps by
/// default: Darknet's detection threshold (`-thresh 0.25`). Evaluation uses everything above
/// 0.01, as the reference does.
pub const DEFAULT_MIN_SCORE: f32 = 0.25;

/// The post-processing score thresholds of the commands that run a network (`predict`,
/// `serve`): what the network's output keeps before anything is shown or planned.
#[derive(clap::Args)]
pub struct ScoreThresholds {
    /// Keep objects whose score is above this.
    #[arg(long, default_value_t = mtgrasp_scene::PostprocessConfig::default().object_score_threshold)]
    pub object_threshold: f32,
    /// Keep grasps whose score is above this.
    #[arg(long, default_value_t = mtgrasp_scene::PostprocessConfig::default().grasp_score_threshold)]
    pub grasp_threshold: f32,
}

impl ScoreThresholds {
    /// The default post-processing with these thresholds.
    pub fn postprocess(&self) -> mtgrasp_scene::PostprocessConfig {
        mtgrasp_scene::PostprocessConfig {
            object_score_threshold: self.object_threshold,
            grasp_score_threshold: self.grasp_threshold,
            ..mtgrasp_scene::PostprocessConfig::default()
        }
    }
}
