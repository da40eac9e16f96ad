//! `mtgrasp data check|show`.

use clap::{Args, Subcommand, ValueEnum};
use mtgrasp_data::{CheckOptions, DatasetFormat};
use std::path::PathBuf;
use std::process::ExitCode;

/// Data set subcommands.
#[derive(Subcommand)]
pub enum DataCommand {
    /// Validate a data set folder and print a summary; exits non-zero if it is broken.
    Check(CheckArgs),
    /// Draw one sample's labels (boxes, grasps, relations) on its image.
    Show(super::data_show::ShowArgs),
}

/// Runs a data subcommand.
pub fn run(c: DataCommand) -> anyhow::Result<ExitCode> {
    match c {
        DataCommand::Check(a) => check(a),
        DataCommand::Show(a) => super::data_show::run_show(a),
    }
}

/// A data set layout on the command line.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FormatArg {
    /// Cornell grasping data set (`pcdNNNNcpos.txt`, ...).
    Cornell,
    /// VMRD v2 (`Annotations/`, `Grasps/`, `JPEGImages/`, `ImageSets/Main/`).
    Vmrd,
}

impl From<FormatArg> for DatasetFormat {
    fn from(f: FormatArg) -> Self {
        match f {
            FormatArg::Cornell => DatasetFormat::Cornell,
            FormatArg::Vmrd => DatasetFormat::Vmrd,
        }
    }
}

/// Arguments of `mtgrasp data check`.
#[derive(Args)]
pub struct CheckArgs {
    /// The data set folder.
    pub dir: PathBuf,
    /// Layout of the folder; detected from its contents when left out.
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// How many errors and how many warnings to list.
    #[arg(long, default_value_t = 20)]
    pub max_problems: usize,
    /// Only read image headers instead of decoding every image and depth file.
    #[arg(long)]
    pub quick: bool,
    /// Print the summary and the problems as one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `mtgrasp data check DIR [--format cornell|vmrd]`: summary table on stdout, then the
/// first errors and warnings; exit 1 when the set has errors.
pub fn check(a: CheckArgs) -> anyhow::Result<ExitCode> {
    let opts = CheckOptions {
        decode_images: !a.quick,
    };
    let report = mtgrasp_data::check(&a.dir, a.format.map(Into::into), &opts)?;
    let errors: Vec<String> = report.errors().map(|p| p.error.to_string()).collect();
    let warnings: Vec<String> = report.warnings().map(|p| p.error.to_string()).collect();
    if a.json {
        let out = serde_json::json!({
            "dir": a.dir,
            "broken": report.is_broken(),
            "summary": report.summary,
            "errors": errors,
            "warnings": warnings,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("{}", a.dir.display());
        print!("{}", report.summary.table());
        for (title, list) in [("warnings", &warnings), ("errors", &errors)] {
            if list.is_empty() {
                continue;
            }
            let shown = list.len().min(a.max_problems);
            if shown == 0 {
                println!("\n{title}: {} (none listed: --max-problems 0)", list.len());
                continue;
            }
            println!("\n{title} ({}, first {shown} listed):", list.len());
            for p in &list[..shown] {
                println!("  {p}");
            }
        }
        println!(
            "\n{}: {} errors, {} warnings",
            if report.is_broken() { "BROKEN" } else { "ok" },
            errors.len(),
            warnings.len()
        );
    }
    if report.is_broken() {
        let listed = if a.json {
            " (in the JSON above)"
        } else if a.max_problems == 0 {
            " (rerun without --max-problems 0 to list them)"
        } else {
            " (the first listed above)"
        };
        anyhow::bail!(
            "{}: broken data set: {} errors{listed}",
            a.dir.display(),
            errors.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}
