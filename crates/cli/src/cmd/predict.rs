//! `mtgrasp predict`: a trained network on images. The logic is in
//! `mtgrasp_infer::predict`.

use clap::Args;
use mtgrasp_data::outputs::OutputPlan;
use mtgrasp_infer::BuiltinModel;
use mtgrasp_infer::files::{find_depth, image_id, list_images, picture_file_name, plan_file_name};
use mtgrasp_infer::predict::{PredictRequest, predict_images};
use mtgrasp_scene::{PickPlan, Target};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `mtgrasp predict`.
#[derive(Args)]
pub struct PredictArgs {
    /// Weights: a `.safetensors` file, a checkpoint folder, or a training output folder
    /// (its best checkpoint, else its last). Left out, a built-in model of `models/`:
    /// `cornell` when --depth is given (one object on a table), else `vmrd-sim` (piles).
    #[arg(long, value_name = "DIR_OR_FILE")]
    pub weights: Option<PathBuf>,
    /// An image, or a folder of `.png` / `.jpg` images (any size).
    #[arg(long, value_name = "FILE_OR_DIR")]
    pub image: PathBuf,
    /// Depth: the image's depth file (float TIFF in metres, 16-bit PNG in millimetres,
    /// Cornell point cloud), or the folder holding the images' depth files. Required when
    /// the network takes RG-D or RGB-D input.
    #[arg(long, value_name = "FILE_OR_DIR")]
    pub depth: Option<PathBuf>,
    /// Plan the picks that reach this object (class name or object index); the plan is
    /// printed and saved as `ID.plan.json`.
    #[arg(long, value_name = "CLASS_OR_INDEX")]
    pub target: Option<Target>,
    /// Output folder: `predictions.jsonl`, one annotated `ID.png` per image. Files in it
    /// that an earlier `predict` wrote are replaced; any other file there is refused
    /// without --force, and an input always.
    #[arg(long, value_name = "DIR", default_value = "predict-out")]
    pub out: PathBuf,
    /// Replace files in --out that `predict` did not write (never an input).
    #[arg(long)]
    pub force: bool,
    /// burn backend: flex (CPU), or in a GPU build cuda, cuda:N, wgpu,
    /// wgpu:N, wgpu:cpu (README, section GPU).
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Forward-pass engine: burn (on --device) or ort (ONNX Runtime on the CPU: needs the
    /// `ort` build feature and the library, see the README).
    #[arg(long, default_value = "burn")]
    pub backend: mtgrasp_infer::Backend,
    /// Post-processing thresholds (the answer / pictures show what scores above
    /// min_score among what they keep).
    #[command(flatten)]
    pub thresholds: super::ScoreThresholds,
    /// The pictures and the pick plan show objects and grasps scoring above this, what a
    /// robot should act on (Darknet's default detection threshold); the predictions file
    /// keeps everything above --object-threshold / --grasp-threshold for `mtgrasp eval`.
    /// Default: the network's calibrated gate (`calibration.toml` beside its weights),
    /// else 0.25.
    #[arg(value_parser = crate::cmd::number_f32, long)]
    pub min_score: Option<f32>,
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn print_plan(plan: &PickPlan) {
    if plan.steps.is_empty() {
        println!(
            "  plan: target {} not visible and nothing detected to remove",
            plan.target
        );
        return;
    }
    let head = if plan.target_visible {
        format!("  plan for {}: {} pick(s)", plan.target, plan.steps.len())
    } else {
        format!(
            "  plan: target {} not visible; remove these, then detect again",
            plan.target
        )
    };
    println!("{head}");
    for (i, s) in plan.steps.iter().enumerate() {
        let grasp = match (&s.grasp, s.grasp_score) {
            (Some(c), Some(g)) => {
                let (cx, cy) = ((c[0][0] + c[2][0]) / 2.0, (c[0][1] + c[2][1]) / 2.0);
                format!("grasp at ({cx:.0}, {cy:.0}) score {g:.2}")
            }
            _ => "no grasp paired".to_string(),
        };
        println!(
            "    {}. object {} {} (score {:.2}): {}; {grasp}",
            i + 1,
            s.object,
            s.class,
            s.score,
            s.reason.describe()
        );
    }
}

/// The images `--image` names, refusing two with the same id (`01121.jpg` and
/// `01121.png`): the predictions file would hold the id twice and one picture would
/// replace the other.
fn images_with_ids(image: &Path) -> anyhow::Result<Vec<(PathBuf, String)>> {
    let mut seen: BTreeMap<String, PathBuf> = BTreeMap::new();
    let mut out = Vec::new();
    for path in list_images(image)? {
        let id = image_id(&path);
        if let Some(first) = seen.insert(id.clone(), path.clone()) {
            anyhow::bail!(
                "{} and {} have the same image id \"{id}\": the predictions file would hold \
                 it twice and one picture would replace the other; rename or move one of them",
                first.display(),
                path.display()
            );
        }
        out.push((path, id));
    }
    Ok(out)
}

/// Checks every output of the run before any work ([`mtgrasp_data::outputs`]): none
/// replaces an image, a depth file or the weights, nor a file `predict` did not write
/// (without --force); then records them as `predict`'s.
fn check_outputs(a: &PredictArgs, weights: &Path) -> anyhow::Result<mtgrasp_data::outputs::Claim> {
    let images = images_with_ids(&a.image)?;
    let mut plan = OutputPlan::new("predict", a.force);
    plan.input("--weights", weights);
    if let Ok(file) = mtgrasp_infer::weights::resolve_weights(weights) {
        plan.input("--weights", &file);
    }
    plan.input("--image", &a.image);
    if let Some(d) = &a.depth {
        plan.input("--depth", d);
    }
    for (path, id) in &images {
        plan.input("--image", path);
        if let Some(d) = &a.depth
            && d.is_dir()
            && let Ok(file) = find_depth(d, id)
        {
            plan.input("--depth", &file);
        }
    }
    let mut files: Vec<(String, Option<&Path>)> = vec![("predictions.jsonl".into(), None)];
    for (path, id) in &images {
        files.push((picture_file_name(id), Some(path.as_path())));
        if a.target.is_some() {
            files.push((plan_file_name(id), Some(path.as_path())));
        }
    }
    plan.folder("--out", &a.out, files);
    plan.check()?;
    Ok(plan.claim()?)
}

/// Runs `mtgrasp predict`.
pub fn run(a: PredictArgs) -> anyhow::Result<ExitCode> {
    let postprocess = a.thresholds.postprocess();
    let weights = crate::cmd::weights_or_builtin(
        a.weights.clone(),
        BuiltinModel::for_input(a.depth.is_some()),
        Some(if a.depth.is_some() {
            "--depth is given"
        } else {
            "no --depth is given"
        }),
    )?;
    if let Some(m) = a.min_score
        && !(0.0..=1.0).contains(&m)
    {
        anyhow::bail!("--min-score must be in [0, 1], got {m}");
    }
    postprocess.validate()?;
    let claim = check_outputs(&a, &weights)?;
    let req = PredictRequest {
        weights,
        image: a.image,
        depth: a.depth,
        target: a.target,
        out: a.out,
        device: a.device,
        backend: a.backend,
        postprocess,
        min_score: a.min_score,
    };
    let summary = predict_images(&req, |r| {
        let best = r.record.grasps.first().map_or("no grasp".to_string(), |g| {
            format!("best grasp {:.2}", g.score)
        });
        let t = &r.timings;
        println!(
            "{}: {} objects ({} above {}), {} grasps ({best}); preprocess {:.1} ms, network {:.1} ms, post-process {:.1} ms",
            r.id,
            r.record.objects.len(),
            r.shown_objects,
            r.min_score,
            r.record.grasps.len(),
            ms(t.preprocess),
            ms(t.network),
            ms(t.postprocess)
        );
        for n in &r.notes {
            println!("  note: {n}");
        }
        if let Some(p) = &r.plan {
            print_plan(p);
        }
    })
    .inspect_err(|_| claim.undo_unused())?;
    let n = summary.images.len();
    // `+ 0.0`: an empty f64 sum is -0.0, printed "-0" (no image succeeded)
    let total: f64 = summary
        .images
        .iter()
        .map(|r| ms(r.timings.total()))
        .sum::<f64>()
        + 0.0;
    println!(
        "{n} image(s) with {} in {:.0} ms ({:.1} ms per image); wrote {} and the pictures in {}",
        summary.weights.display(),
        total,
        total / n.max(1) as f64,
        summary.predictions.display(),
        req.out.display()
    );
    for (_, message) in &summary.failed {
        eprintln!("error: {message}");
    }
    if !summary.failed.is_empty() {
        eprintln!(
            "{} of {} image(s) could not be predicted (listed above); the predictions file holds the others",
            summary.failed.len(),
            summary.failed.len() + n
        );
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}
