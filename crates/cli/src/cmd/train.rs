//! `mtgrasp train` and `mtgrasp train-cv`. The loop is in `mtgrasp_train`.

use anyhow::Context;
use clap::{Args, ValueEnum};
use mtgrasp_train::config::{SplitKind, TrainConfig};
use mtgrasp_train::cv::{CvOptions, train_cv};
use mtgrasp_train::trainer::{Outcome, TrainOptions, train};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The exit code of a run stopped by Ctrl-C (128 + SIGINT, as shells report it).
const INTERRUPTED: u8 = 130;

/// Options shared by `train` and `train-cv` that override the config file.
#[derive(Args)]
pub struct Overrides {
    /// Output folder (overrides `train.out`).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Data set folder (overrides `data.path`).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Total epochs (overrides `train.epochs`).
    #[arg(long)]
    pub epochs: Option<u32>,
    /// burn backend: flex (CPU), or in a GPU build cuda, cuda:N, wgpu,
    /// wgpu:N, wgpu:cpu (README, section GPU) (overrides `train.device`).
    #[arg(long)]
    pub device: Option<String>,
    /// Start from these weights (a pre-trained network of the same model configuration)
    /// instead of a random initialisation (overrides `train.init`).
    #[arg(long, value_name = "WEIGHTS")]
    pub init: Option<PathBuf>,
    /// No progress bar and no per-epoch lines.
    #[arg(long)]
    pub quiet: bool,
}

/// Arguments of `mtgrasp train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Training configuration (TOML; see `configs/`).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Continue the run in the output folder from its last checkpoint (same optimiser
    /// state, schedule and data order).
    #[arg(long)]
    pub resume: bool,
    /// With --resume: continue even though the configuration differs from the run's in
    /// more than `train.epochs` (the differences are recorded in the run's
    /// `config-changes.txt`).
    #[arg(long, requires = "resume")]
    pub allow_config_change: bool,
    /// Overrides of the config file.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// A split protocol on the command line.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SplitArg {
    /// Image-wise folds.
    Image,
    /// Object-wise folds (every image of one object in one fold).
    Object,
}

/// Arguments of `mtgrasp train-cv`.
#[derive(Args)]
pub struct TrainCvArgs {
    /// Training configuration (TOML); its `[data]` split settings are replaced by these.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Number of folds.
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    /// Image-wise or object-wise folds.
    #[arg(long, value_enum, default_value_t = SplitArg::Image)]
    pub split: SplitArg,
    /// Continue interrupted folds and skip finished ones.
    #[arg(long)]
    pub resume: bool,
    /// Print the result as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Overrides of the config file.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// Reads the config and applies the command-line overrides (checked again afterwards).
fn load_config(path: &Path, o: &Overrides) -> anyhow::Result<TrainConfig> {
    let mut cfg = TrainConfig::load(path)?;
    if let Some(out) = &o.out {
        cfg.train.out = out.clone();
    }
    if let Some(d) = &o.data {
        cfg.data.path = d.clone();
    }
    if let Some(e) = o.epochs {
        cfg.train.epochs = e;
    }
    if let Some(d) = &o.device {
        cfg.train.device = d.clone();
    }
    if o.quiet {
        cfg.train.progress = false;
    }
    if let Some(w) = &o.init {
        cfg.train.init = Some(w.clone());
    }
    cfg.validate(path)?;
    Ok(cfg)
}

/// A flag set by the first Ctrl-C (the run saves and stops after its current step); a
/// second Ctrl-C quits at once.
fn ctrl_c_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || {
        if f.swap(true, Ordering::SeqCst) {
            eprintln!("\nsecond Ctrl-C: quitting without saving");
            std::process::exit(i32::from(INTERRUPTED));
        }
        eprintln!(
            "\nCtrl-C: stopping after this step and saving a checkpoint (Ctrl-C again to quit now)"
        );
    })
    .context("cannot install the Ctrl-C handler")?;
    Ok(flag)
}

/// The command that resumes a run.
fn resume_command(sub: &str, config: &Path, o: &Overrides, extra: &str) -> String {
    let mut s = format!(
        "mtgrasp {sub} --config {}{extra} --resume",
        config.display()
    );
    if let Some(out) = &o.out {
        s.push_str(&format!(" --out {}", out.display()));
    }
    if let Some(d) = &o.data {
        s.push_str(&format!(" --data {}", d.display()));
    }
    if let Some(e) = o.epochs {
        s.push_str(&format!(" --epochs {e}"));
    }
    s
}

/// Runs `mtgrasp train`.
pub fn run_train(a: TrainArgs) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&a.config, &a.overrides)?;
    let stop = ctrl_c_flag()?;
    let summary = train(
        &cfg,
        &a.config,
        TrainOptions {
            resume: a.resume,
            stop,
            quiet: a.overrides.quiet,
            on_step: None,
            allow_config_change: a.allow_config_change,
        },
    )?;
    let s = &summary.state;
    if summary.outcome == Outcome::Interrupted {
        println!(
            "interrupted at epoch {}, step {}; checkpoint in {}",
            s.epochs_done + 1,
            s.step,
            summary.out.join("checkpoints/last").display()
        );
        println!(
            "resume with: {}",
            resume_command("train", &a.config, &a.overrides, "")
        );
        return Ok(ExitCode::from(INTERRUPTED));
    }
    let last = s.history.last();
    println!(
        "trained {} epochs ({} steps) in {:.0} s; output in {}",
        s.epochs_done,
        s.step,
        s.elapsed_seconds,
        summary.out.display()
    );
    if let Some(l) = last {
        let val = l
            .validation
            .first()
            .map_or(String::new(), |(n, v)| format!(", {n} {:.1}%", 100.0 * v));
        println!(
            "final epoch {}: loss {:.4}{val}",
            l.epoch,
            l.loss("total").unwrap_or(f64::NAN)
        );
    }
    match &s.best {
        Some(b) => println!(
            "best {}: {:.1}% at epoch {} ({})",
            b.metric,
            100.0 * b.value,
            b.epoch,
            summary.out.join("checkpoints/best").display()
        ),
        None => println!("no validation was run (train.validate_every = 0)"),
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `mtgrasp train-cv`.
pub fn run_train_cv(a: TrainCvArgs) -> anyhow::Result<ExitCode> {
    let cfg = load_config(&a.config, &a.overrides)?;
    let stop = ctrl_c_flag()?;
    let split = match a.split {
        SplitArg::Image => SplitKind::Image,
        SplitArg::Object => SplitKind::Object,
    };
    let run = train_cv(
        &cfg,
        &a.config,
        &CvOptions {
            folds: a.folds,
            split,
            resume: a.resume,
            stop,
            quiet: a.overrides.quiet,
        },
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&run.summary)?);
    } else {
        print!("{}", run.summary.table());
    }
    if run.interrupted {
        let extra = format!(" --folds {} --split {}", a.folds, split.name());
        eprintln!(
            "interrupted during fold {}; resume with: {}",
            run.summary.folds.len(),
            resume_command("train-cv", &a.config, &a.overrides, &extra)
        );
        return Ok(ExitCode::from(INTERRUPTED));
    }
    Ok(ExitCode::SUCCESS)
}
