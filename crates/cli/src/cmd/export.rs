//! `mtgrasp export`: a trained network as an ONNX graph (`mtgrasp_onnx::export`).

use anyhow::Context;
use clap::Args;
use mtgrasp_infer::weights::resolve_weights;
use mtgrasp_model::{Device, MultiTaskNet};
use mtgrasp_onnx::{ExportOptions, output_names, write_onnx};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `mtgrasp export`.
#[derive(Args)]
pub struct ExportArgs {
    /// Weights: a `.safetensors` file, a checkpoint folder, or a training output folder.
    #[arg(long, value_name = "DIR_OR_FILE")]
    pub weights: PathBuf,
    /// The ONNX file to write (atomically). A file of that name that exists is replaced
    /// only with --force, and the weights never.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Replace --out when it exists (never the weights).
    #[arg(long)]
    pub force: bool,
    /// ONNX opset (13 to 21).
    #[arg(long, default_value_t = ExportOptions::default().opset)]
    pub opset: i64,
}

/// Runs `mtgrasp export`.
pub fn run(a: ExportArgs) -> anyhow::Result<ExitCode> {
    let file = resolve_weights(&a.weights)?;
    if a.out.is_dir() {
        anyhow::bail!(
            "{}: --out is a folder; name the .onnx file to write",
            a.out.display()
        );
    }
    // `newdir/` names a folder, which the system would only say is "Not a directory".
    if a.out
        .as_os_str()
        .to_string_lossy()
        .ends_with(std::path::MAIN_SEPARATOR)
    {
        anyhow::bail!(
            "{}: --out ends with {}, so it names a folder; name the .onnx file to write \
             (for example {}model.onnx)",
            a.out.display(),
            std::path::MAIN_SEPARATOR,
            a.out.display()
        );
    }
    if let Some(dir) = a.out.parent().filter(|p| !p.as_os_str().is_empty())
        && !dir.is_dir()
    {
        mtgrasp_data::atomic::check_output_folder(dir, "the folder of --out")?;
        anyhow::bail!(
            "{}: the folder of --out does not exist; make it first",
            dir.display()
        );
    }
    let mut plan = mtgrasp_data::outputs::OutputPlan::new("export", a.force);
    plan.input("--weights", &a.weights)
        .input("--weights", &file)
        .file(&a.out);
    plan.check()?;
    let net = MultiTaskNet::load(&file, &Device::flex())?;
    let opts = ExportOptions { opset: a.opset };
    write_onnx(&net, &a.out, &opts).with_context(|| format!("exporting {}", file.display()))?;
    let cfg = net.config();
    println!(
        "wrote {} from {} (opset {}, input [batch, {}, height, width] with height = width = {} \
         as trained; outputs {})",
        a.out.display(),
        file.display(),
        a.opset,
        cfg.input.mode.channels(),
        cfg.input.size,
        output_names(cfg).join(", ")
    );
    Ok(ExitCode::SUCCESS)
}
