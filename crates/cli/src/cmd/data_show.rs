//! `mtgrasp data show`: one sample's labels drawn on its image.

use super::data::FormatArg;
use anyhow::Context;
use clap::Args;
use mtgrasp_data::Dataset;
use mtgrasp_data::image_io::load_rgb;
use mtgrasp_data::outputs::OutputPlan;
use mtgrasp_infer::files::save_png;
use mtgrasp_scene::draw::{DrawStyle, draw_sample};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `mtgrasp data show`.
#[derive(Args)]
pub struct ShowArgs {
    /// The data set folder.
    pub dir: PathBuf,
    /// Sample id as the data set names it (Cornell `pcdNNNN`, VMRD `NNNNN`).
    #[arg(long, value_name = "ID")]
    pub sample: String,
    /// Output PNG file; one that exists is replaced only with --force, an input never.
    #[arg(long, value_name = "FILE.png")]
    pub out: PathBuf,
    /// Replace --out when it exists (never an input).
    #[arg(long)]
    pub force: bool,
    /// Data set format; guessed from the folder when left out.
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
}

/// Runs `mtgrasp data show`: boxes with class names, grasp rectangles (opening edges red,
/// jaw edges blue; negatives faint) and relation arrows from child to parent.
pub fn run_show(a: ShowArgs) -> anyhow::Result<ExitCode> {
    // The picture goes to a .png file only, so that a mistyped --out cannot replace a
    // label file, an image of another format or a folder.
    let png = a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png || a.out.is_dir() {
        anyhow::bail!(
            "{}: --out must name a .png file for the picture",
            a.out.display()
        );
    }
    let dataset = match a.format {
        Some(f) => Dataset::load_as(&a.dir, f.into()),
        None => Dataset::load(&a.dir),
    }?;
    let sample = dataset.sample(&a.sample).with_context(|| {
        let mut ids: Vec<&str> = dataset
            .samples
            .iter()
            .take(5)
            .map(|s| s.id.as_str())
            .collect();
        if dataset.samples.len() > 5 {
            ids.push("...");
        }
        format!(
            "{}: no sample \"{}\" ({} samples: {})",
            a.dir.display(),
            a.sample,
            dataset.samples.len(),
            ids.join(", ")
        )
    })?;
    let mut plan = OutputPlan::new("data show", a.force);
    plan.input("the data set", &a.dir)
        .input("the sample's image", &sample.image_path);
    if let Some(d) = &sample.depth_path {
        plan.input("the sample's depth", d);
    }
    plan.file(&a.out).check()?;
    let mut img = load_rgb(&sample.image_path)?;
    draw_sample(&mut img, sample, &dataset.classes, &DrawStyle::default());
    save_png(&a.out, &img)?;
    let positives = sample.positive_grasps().count();
    eprintln!(
        "{}: {} objects, {positives} positive and {} negative grasps -> {}",
        sample.id,
        sample.objects.len(),
        sample.grasps.len() - positives,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
