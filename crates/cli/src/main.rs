//! `mtgrasp`: the command line. It parses arguments and wires the crates together; the
//! logic lives in the library crates (see the workspace README for the map).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;
mod headless;

/// Object detection with reasoning and grasp detection for picking a chosen object out of
/// a pile, from one RGB-D camera.
#[derive(Parser)]
#[command(name = "mtgrasp", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect a data set: validate it, or draw one sample's labels.
    #[command(subcommand)]
    Data(cmd::data::DataCommand),
    /// Score a predictions file against a data set with the field's metrics.
    #[command(subcommand)]
    Eval(cmd::eval::EvalCommand),
    /// Print the pick sequence that reaches a target object.
    Plan(cmd::plan::PlanArgs),
    /// Draw every record of a predictions file on its image.
    Draw(cmd::plan::DrawArgs),
    /// Train the multi-task network from a TOML config.
    Train(cmd::train::TrainArgs),
    /// Cornell protocol: train and evaluate every fold of a k-fold split.
    TrainCv(cmd::train::TrainCvArgs),
    /// Run a trained network on images: predictions file, pictures, pick plan.
    Predict(cmd::predict::PredictArgs),
    /// Serve the network over HTTP next to a robot: metric grasp poses from RGB-D frames.
    Serve(cmd::serve::ServeArgs),
    /// Run the network as a ROS 2 node: camera topics in, grasp poses and the plan out.
    Ros2(cmd::ros2::Ros2Args),
    /// Simulate piles of objects and write a labelled data set.
    Synth(cmd::synth::SynthArgs),
    /// The paper's robot experiments in the simulator: closed-loop target picking.
    SimBench(cmd::sim_bench::SimBenchArgs),
    /// The whole pipeline on built-in synthetic data: synth, train, predict, eval, plan.
    Demo(cmd::demo::DemoArgs),
    /// Choose a pile network's relation threshold and object-score gate on validation
    /// piles; writes the calibration.toml that travels with its weights.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Write a trained network as an ONNX graph (batch norm folded).
    Export(cmd::export::ExportArgs),
    /// Time the forward pass of burn, ONNX Runtime and PyTorch in one run, a training
    /// step, and the end-to-end frame.
    Bench(cmd::bench::BenchArgs),
}

/// Runs one subcommand.
fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Data(c) => cmd::data::run(c),
        Command::Eval(c) => cmd::eval::run(c),
        Command::Plan(a) => cmd::plan::run_plan(a),
        Command::Draw(a) => cmd::plan::run_draw(a),
        Command::Train(a) => cmd::train::run_train(a),
        Command::TrainCv(a) => cmd::train::run_train_cv(a),
        Command::Predict(a) => cmd::predict::run(a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Ros2(a) => cmd::ros2::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::SimBench(a) => cmd::sim_bench::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Bench(a) => cmd::bench::run(a),
    }
}

/// Runs the command line `args` (without the program name) as `mtgrasp` would: the demo
/// chains real subcommands through this, so what it prints can be typed by hand.
pub(crate) fn run_command_line(args: &[String]) -> anyhow::Result<ExitCode> {
    let cli =
        Cli::try_parse_from(std::iter::once("mtgrasp".to_string()).chain(args.iter().cloned()))?;
    dispatch(cli.command)
}

fn main() -> ExitCode {
    headless::quiet_mesa_without_session();
    let cli = Cli::parse();
    match dispatch(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes as one line, `outer: cause: cause`, leaving out a cause whose
/// text the line already holds: an error that quotes its source (`post-processing: {0}`)
/// and also reports it as its source would otherwise print it twice.
fn error_text(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if text.is_empty() || out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("post-processing: {0}")]
    struct Quoting(#[from] std::io::Error);

    #[test]
    fn error_text_prints_each_cause_once() {
        let inner = std::io::Error::other("object 3 scores 0.1");
        let e = anyhow::Error::new(Quoting(inner)).context("plan for image 7");
        assert_eq!(
            error_text(&e),
            "plan for image 7: post-processing: object 3 scores 0.1"
        );
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_text(&plain), "outer: inner");
    }
}
