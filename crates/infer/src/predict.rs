//! `mtgrasp predict`: a trained network on one image or a folder of images.
//!
//! For each image: decode it ([`load_colour`]), find its depth image when the network's
//! input mode needs one ([`find_depth`]), run [`Predictor::predict`] (letterbox or centred
//! crop, outputs mapped back to the image's pixels), take the confident view at
//! `min_score` ([`ConfidentView`], the same one `mtgrasp plan` and `draw` use), draw it
//! (with the pick plan) on the image, and with a target plan the picks that reach it.
//! Writes `predictions.jsonl` (the full scenes, for `mtgrasp eval`), `ID.png` per image and
//! `ID.plan.json` per image with a target (object indices those of the predictions file).

use crate::InferError;
use crate::files::{
    find_depth, image_id, list_images, load_colour, picture_file_name, plan_file_name, save_json,
    save_png,
};
use crate::predictor::{Predictor, Timings};
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::load_depth;
use mtgrasp_model::Device;
use mtgrasp_scene::draw::{DrawStyle, draw_scene};
use mtgrasp_scene::{
    ConfidentView, Gates, PickPlan, PostprocessConfig, PredictionRecord, Scene, Target,
    write_predictions,
};
use std::path::{Path, PathBuf};

/// What to predict and where to put it.
#[derive(Debug, Clone)]
pub struct PredictRequest {
    /// A weights file, a checkpoint folder or a run folder
    /// ([`crate::weights::resolve_weights`]).
    pub weights: PathBuf,
    /// An image file, or a folder of `.png` / `.jpg` / `.jpeg` images.
    pub image: PathBuf,
    /// The depth image of `image`, or a folder holding the depth images of the images
    /// (see [`find_depth`]); needed when the network takes depth.
    pub depth: Option<PathBuf>,
    /// Plan the picks that reach this object.
    pub target: Option<Target>,
    /// Output folder.
    pub out: PathBuf,
    /// burn backend name (`flex`, `cuda`, `wgpu`).
    pub device: String,
    /// The engine of the forward pass (burn on `device`, or ONNX Runtime).
    pub backend: crate::Backend,
    /// Post-processing thresholds of the predictions file (the evaluation keeps every
    /// detection above them: 0.01 by default, as the reference).
    pub postprocess: PostprocessConfig,
    /// The pictures and the pick plan show objects and grasps scoring above this: what a
    /// robot should act on ([`ConfidentView`]). `None`: the network's calibrated gate
    /// ([`crate::Calibration`]), else [`DEFAULT_MIN_SCORE`].
    pub min_score: Option<f32>,
}

pub use mtgrasp_scene::DEFAULT_MIN_SCORE;

/// The outcome for one image.
#[derive(Debug, Clone)]
pub struct ImageResult {
    /// The image file.
    pub path: PathBuf,
    /// The image id ([`image_id`]).
    pub id: String,
    /// The predictions record.
    pub record: PredictionRecord,
    /// The pick plan, with a target (made from the objects above
    /// [`ImageResult::min_score`], numbered as in `record`).
    pub plan: Option<PickPlan>,
    /// How many objects score above [`ImageResult::min_score`]: those drawn and planned.
    pub shown_objects: usize,
    /// The gate the pictures and the plan used (the request's, or the calibrated one).
    pub min_score: f32,
    /// Where the time went.
    pub timings: Timings,
    /// Things worth telling the user (alpha dropped, depth ignored).
    pub notes: Vec<String>,
    /// The annotated picture.
    pub drawing: PathBuf,
}

/// What a whole prediction run did.
#[derive(Debug, Clone)]
pub struct PredictSummary {
    /// The weights file used.
    pub weights: PathBuf,
    /// Per image that succeeded, in file-name order.
    pub images: Vec<ImageResult>,
    /// The images that could not be predicted, with the error (the run goes on without
    /// them).
    pub failed: Vec<(PathBuf, String)>,
    /// The predictions file written (the images that succeeded).
    pub predictions: PathBuf,
}

/// Checks that `--out` can hold the outputs without writing over an input: it must be a
/// folder (or not exist yet), and neither the image folder nor the depth folder.
fn check_out(req: &PredictRequest) -> Result<(), InferError> {
    mtgrasp_data::atomic::check_output_folder(&req.out, "--out")?;
    let same = |a: &Path| {
        let (Ok(a), Ok(b)) = (a.canonicalize(), req.out.canonicalize()) else {
            return false;
        };
        a == b
    };
    for (flag, input) in [
        ("--image", Some(&req.image)),
        ("--depth", req.depth.as_ref()),
    ] {
        if let Some(dir) = input.filter(|d| d.is_dir())
            && same(dir)
        {
            return Err(InferError::file(
                &req.out,
                format!(
                    "--out is the {flag} folder; the pictures would be written among the inputs: choose another folder"
                ),
            ));
        }
    }
    Ok(())
}

/// Checks `--depth` against `--image`: a file for a file, a folder for a folder.
fn check_depth_arg(req: &PredictRequest, single: bool) -> Result<(), InferError> {
    match &req.depth {
        Some(d) if single && !d.is_file() => Err(InferError::file(
            d,
            "--depth must be a depth image file when --image is one image",
        )),
        Some(d) if !single && !d.is_dir() => Err(InferError::file(
            d,
            "--depth must be a folder when --image is a folder",
        )),
        _ => Ok(()),
    }
}

/// The depth image of `path` the request gives, if the network needs one.
fn depth_for(
    req: &PredictRequest,
    predictor: &Predictor,
    path: &Path,
    id: &str,
    size: (u32, u32),
    notes: &mut Vec<String>,
) -> Result<Option<DepthImage>, InferError> {
    let mode = predictor.config().input.mode;
    match (&req.depth, mode.needs_depth()) {
        (None, true) => Err(InferError::file(
            path,
            format!("the network takes {mode:?} input and needs a depth image: pass --depth"),
        )),
        (Some(_), false) => {
            notes.push(format!("depth ignored (the network takes {mode:?} input)"));
            Ok(None)
        }
        (None, false) => Ok(None),
        (Some(d), true) => {
            let file = if req.image.is_file() {
                d.clone()
            } else {
                find_depth(d, id)?
            };
            let depth = load_depth(&file)?;
            if (depth.width, depth.height) != size {
                return Err(InferError::file(
                    &file,
                    format!(
                        "depth is {}x{}, the image {} is {}x{}",
                        depth.width,
                        depth.height,
                        path.display(),
                        size.0,
                        size.1
                    ),
                ));
            }
            Ok(Some(depth))
        }
    }
}

/// Runs the request; `on_image` sees each image's result as soon as it is ready.
pub fn predict_images(
    req: &PredictRequest,
    mut on_image: impl FnMut(&ImageResult),
) -> Result<PredictSummary, InferError> {
    if let Some(m) = req.min_score
        && !(0.0..=1.0).contains(&m)
    {
        return Err(InferError::Invalid(format!(
            "--min-score must be in [0, 1], got {m}"
        )));
    }
    req.postprocess.validate()?;
    let images = list_images(&req.image)?;
    check_depth_arg(req, req.image.is_file())?;
    check_out(req)?;
    let device: Device = mtgrasp_model::device_from_name(&req.device)?;
    let (predictor, weights) = Predictor::load(&req.weights, device, req.postprocess.clone())?;
    let predictor = predictor.with_backend(req.backend)?;
    // The calibration's gates unless --min-score is given.
    let gates = predictor.gates().with_min_score(req.min_score);
    if let Some(t) = &req.target {
        t.check_known(&predictor.config().classes)?;
    }
    // An older predictions file must not stay beside new pictures if this run stops.
    let predictions = req.out.join("predictions.jsonl");
    if predictions.is_file() {
        std::fs::remove_file(&predictions)
            .map_err(|e| InferError::file(&predictions, e.to_string()))?;
    }
    let mut results = Vec::with_capacity(images.len());
    let mut failed = Vec::new();
    for path in &images {
        match predict_one(req, &predictor, path, gates) {
            Ok(result) => {
                on_image(&result);
                results.push(result);
            }
            // A plan or drawing error is as much about this image as a decoding one:
            // report it and go on with the others.
            Err(e) => failed.push((path.clone(), e.to_string())),
        }
    }
    let records: Vec<PredictionRecord> = results.iter().map(|r| r.record.clone()).collect();
    write_predictions(&predictions, &records)
        .map_err(|e| InferError::file(&predictions, e.to_string()))?;
    Ok(PredictSummary {
        weights,
        images: results,
        failed,
        predictions,
    })
}

/// Predicts, draws and plans one image.
fn predict_one(
    req: &PredictRequest,
    predictor: &Predictor,
    path: &Path,
    gates: Gates,
) -> Result<ImageResult, InferError> {
    let id = image_id(path);
    let (mut rgb, note) = load_colour(path)?;
    let mut notes: Vec<String> = note.into_iter().collect();
    let depth = depth_for(req, predictor, path, &id, rgb.dimensions(), &mut notes)?;
    let (scene, timings) = predictor
        .predict(&rgb, depth.as_ref())
        .map_err(|e| InferError::file(path, e.to_string()))?;
    // Plan and draw from exactly what the predictions file keeps (it has no dropped
    // relations), so that `mtgrasp plan --pred` on the file gives this same plan.
    let record = scene.to_record(&id);
    let scene = Scene::from_record(&record)?;
    let view = ConfidentView::with_gates(&scene, gates.objects, gates.grasps)?;
    let plan = match &req.target {
        Some(t) => Some(view.plan(&id, t, None)?),
        None => None,
    };
    draw_scene(&mut rgb, &view.scene, plan.as_ref(), &DrawStyle::default());
    let drawing = req.out.join(picture_file_name(&id));
    save_png(&drawing, &rgb)?;
    let plan = plan.map(|p| p.map_objects(&view.original));
    if let Some(p) = &plan {
        save_json(&req.out.join(plan_file_name(&id)), p)?;
    }
    Ok(ImageResult {
        shown_objects: view.scene.objects.len(),
        min_score: gates.objects,
        path: path.to_path_buf(),
        record,
        id,
        plan,
        timings,
        notes,
        drawing,
    })
}
