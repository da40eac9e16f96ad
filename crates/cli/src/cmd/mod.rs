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
