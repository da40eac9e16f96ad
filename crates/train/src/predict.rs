//! `mtgrasp predict`: a trained network on one image or a folder of images.
//!
//! For each image: decode it (colour; an alpha channel is dropped with a note, a grey
//! image is refused, as the network was trained on colour), find its depth image when the
//! network's input mode needs one, run [`Predictor::predict`] (letterbox or centred crop,
//! outputs mapped back to the image's pixels), draw the scene (and pick plan) on the image,
//! and, with a target, plan the picks that reach it. Writes `predictions.jsonl` (SPEC
//! section 6), `ID.png` per image and `ID.plan.json` per image with a target.
//!
//! Image ids are file stems, with Cornell's `r` suffix removed (`pcd0100r.png` is
//! `pcd0100`, the id its labels use), so that `mtgrasp eval` matches them to a data set.

use crate::TrainError;
use crate::inference::{Predictor, Timings};
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::{RgbImage, load_depth};
use mtgrasp_model::{Device, colour_image};
use mtgrasp_scene::draw::{DrawStyle, draw_scene, output_file_name, save_png};
use mtgrasp_scene::{
    PickPlan, PostprocessConfig, PredictionRecord, Scene, Target, plan_pick, write_predictions,
};
use std::path::{Path, PathBuf};

/// What to predict and where to put it.
#[derive(Debug, Clone)]
pub struct PredictRequest {
    /// A weights file, a checkpoint folder or a run folder
    /// ([`crate::inference::resolve_weights`]).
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
    /// Post-processing thresholds of the predictions file (the evaluation keeps every
    /// detection above them: 0.01 by default, as the reference).
    pub postprocess: PostprocessConfig,
    /// The pictures and the pick plan show objects and grasps scoring above this (and above
    /// the thresholds of `postprocess`): what a robot should act on. The network's output
    /// is post-processed again with it, so relations are found among these objects only.
    pub min_score: f32,
}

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
    /// [`PredictRequest::min_score`]).
    pub plan: Option<PickPlan>,
    /// How many objects score above [`PredictRequest::min_score`]: those drawn and planned.
    pub shown_objects: usize,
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
    /// Per image, in file-name order.
    pub images: Vec<ImageResult>,
    /// The predictions file written.
    pub predictions: PathBuf,
}

/// The id of an image file: its stem, without Cornell's trailing `r` (`pcdNNNNr`).
pub fn image_id(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let b = stem.as_bytes();
    let cornell = b.len() == 8
        && stem.starts_with("pcd")
        && b[3..7].iter().all(u8::is_ascii_digit)
        && b[7] == b'r';
    if cornell { stem[..7].to_string() } else { stem }
}

/// The images `path` names: the file itself, or the `.png` / `.jpg` / `.jpeg` files of a
/// folder, sorted by name.
pub fn list_images(path: &Path) -> Result<Vec<PathBuf>, TrainError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    if !path.is_dir() {
        return Err(TrainError::file(path, "no such image file or folder"));
    }
    let rd = std::fs::read_dir(path).map_err(|e| TrainError::file(path, e.to_string()))?;
    let mut out: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg")
                })
        })
        .collect();
    out.sort();
    if out.is_empty() {
        return Err(TrainError::file(
            path,
            "no .png / .jpg / .jpeg image in this folder",
        ));
    }
    Ok(out)
}

/// The depth file of image `id` in folder `dir`: the first of `IDd.tiff` (Cornell),
/// `ID.png`, `ID.tiff`, `ID.tif`, `Depth/ID.png` (VMRD layout), `ID.txt` (a Cornell point
/// cloud) that exists; the error lists what was tried.
pub fn find_depth(dir: &Path, id: &str) -> Result<PathBuf, TrainError> {
    let names = [
        format!("{id}d.tiff"),
        format!("{id}.png"),
        format!("{id}.tiff"),
        format!("{id}.tif"),
        format!("Depth/{id}.png"),
        format!("{id}.txt"),
    ];
    names
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            TrainError::file(
                dir,
                format!("no depth image for {id:?} (tried {})", names.join(", ")),
            )
        })
}

/// Decodes a colour image (see the module doc): `(image, note)`.
pub fn load_colour(path: &Path) -> Result<(RgbImage, Option<String>), TrainError> {
    let img = image::open(path)
        .map_err(|e| TrainError::file(path, format!("cannot read the image: {e}")))?;
    let note = img
        .color()
        .has_alpha()
        .then(|| "alpha channel dropped (the network takes RGB)".to_string());
    let rgb = colour_image(&img).map_err(|e| TrainError::file(path, e.to_string()))?;
    Ok((rgb, note))
}

/// Runs the request; `on_image` sees each image's result as soon as it is ready.
pub fn predict_images(
    req: &PredictRequest,
    mut on_image: impl FnMut(&ImageResult),
) -> Result<PredictSummary, TrainError> {
    if !(0.0..=1.0).contains(&req.min_score) {
        return Err(TrainError::Run(format!(
            "the score for pictures and plans must be in [0, 1], got {}",
            req.min_score
        )));
    }
    let confident = PostprocessConfig {
        object_score_threshold: req.min_score.max(req.postprocess.object_score_threshold),
        grasp_score_threshold: req.min_score.max(req.postprocess.grasp_score_threshold),
        ..req.postprocess.clone()
    };
    let images = list_images(&req.image)?;
    let single = req.image.is_file();
    if let Some(d) = &req.depth {
        if single && !d.is_file() {
            return Err(TrainError::file(
                d,
                "--depth must be a depth image file when --image is one image",
            ));
        }
        if !single && !d.is_dir() {
            return Err(TrainError::file(
                d,
                "--depth must be a folder when --image is a folder",
            ));
        }
    }
    let device: Device = mtgrasp_model::device_from_name(&req.device)?;
    let (predictor, weights) = Predictor::load(&req.weights, device, req.postprocess.clone())?;
    let needs_depth = predictor.config().input.mode.needs_depth();
    let mode = predictor.config().input.mode;
    let mut results = Vec::with_capacity(images.len());
    for path in &images {
        let id = image_id(path);
        let (mut rgb, note) = load_colour(path)?;
        let mut notes: Vec<String> = note.into_iter().collect();
        let depth: Option<DepthImage> = match (&req.depth, needs_depth) {
            (None, true) => {
                return Err(TrainError::file(
                    path,
                    format!(
                        "the network takes {mode:?} input and needs a depth image: pass --depth"
                    ),
                ));
            }
            (Some(_), false) => {
                notes.push(format!("depth ignored (the network takes {mode:?} input)"));
                None
            }
            (None, false) => None,
            (Some(d), true) => {
                let file = if single {
                    d.clone()
                } else {
                    find_depth(d, &id)?
                };
                let depth = load_depth(&file)?;
                if (depth.width, depth.height) != rgb.dimensions() {
                    return Err(TrainError::file(
                        &file,
                        format!(
                            "depth is {}x{}, the image {} is {}x{}",
                            depth.width,
                            depth.height,
                            path.display(),
                            rgb.width(),
                            rgb.height()
                        ),
                    ));
                }
                Some(depth)
            }
        };
        let (views, timings) = predictor
            .predict_views(&rgb, depth.as_ref(), std::slice::from_ref(&confident))
            .map_err(|e| TrainError::file(path, e.to_string()))?;
        let [scene, shown]: [Scene; 2] = views
            .try_into()
            .map_err(|_| TrainError::Run("post-processing returned no scene".into()))?;
        let plan = match &req.target {
            Some(t) => Some(plan_pick(&shown, &id, t, None)?),
            None => None,
        };
        draw_scene(&mut rgb, &shown, plan.as_ref(), &DrawStyle::default());
        let drawing = req.out.join(output_file_name(&id));
        save_png(&drawing, &rgb).map_err(|e| TrainError::file(&e.path, e.message))?;
        if let Some(p) = &plan {
            let file = req.out.join(format!(
                "{}.plan.json",
                output_file_name(&id).trim_end_matches(".png")
            ));
            let json =
                serde_json::to_vec_pretty(p).map_err(|e| TrainError::file(&file, e.to_string()))?;
            mtgrasp_data::atomic::write_atomic_bytes(&file, &json)?;
        }
        let result = ImageResult {
            shown_objects: shown.objects.len(),
            path: path.clone(),
            record: scene.to_record(&id),
            id,
            plan,
            timings,
            notes,
            drawing,
        };
        on_image(&result);
        results.push(result);
    }
    let predictions = req.out.join("predictions.jsonl");
    let records: Vec<PredictionRecord> = results.iter().map(|r| r.record.clone()).collect();
    write_predictions(&predictions, &records)
        .map_err(|e| TrainError::file(&predictions, e.to_string()))?;
    Ok(PredictSummary {
        weights,
        images: results,
        predictions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_drop_cornells_r_only() {
        assert_eq!(image_id(Path::new("/x/pcd0100r.png")), "pcd0100");
        assert_eq!(image_id(Path::new("01076.jpg")), "01076");
        assert_eq!(image_id(Path::new("pcd01r.png")), "pcd01r");
        assert_eq!(image_id(Path::new("colour.png")), "colour");
    }

    #[test]
    fn grey_images_are_refused_and_alpha_is_noted() {
        let dir = tempfile::tempdir().unwrap();
        let grey = dir.path().join("grey.png");
        image::GrayImage::new(8, 8).save(&grey).unwrap();
        let e = load_colour(&grey).unwrap_err().to_string();
        assert!(e.contains("grey.png") && e.contains("channel"), "{e}");
        let rgba = dir.path().join("rgba.png");
        image::RgbaImage::new(8, 8).save(&rgba).unwrap();
        let (img, note) = load_colour(&rgba).unwrap();
        assert_eq!(img.dimensions(), (8, 8));
        assert!(note.unwrap().contains("alpha"));
        let bad = dir.path().join("bad.png");
        std::fs::write(&bad, b"not a png").unwrap();
        assert!(
            load_colour(&bad)
                .unwrap_err()
                .to_string()
                .contains("bad.png")
        );
    }

    #[test]
    fn depth_lookup_lists_what_it_tried() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("pcd0100d.tiff"), b"x").unwrap();
        assert_eq!(
            find_depth(dir.path(), "pcd0100").unwrap(),
            dir.path().join("pcd0100d.tiff")
        );
        let e = find_depth(dir.path(), "01076").unwrap_err().to_string();
        assert!(
            e.contains("01076.png") && e.contains("Depth/01076.png"),
            "{e}"
        );
    }

    #[test]
    fn folders_list_colour_images_only() {
        let dir = tempfile::tempdir().unwrap();
        for n in ["b.jpg", "a.png", "pcd0100d.tiff", "notes.txt"] {
            std::fs::write(dir.path().join(n), b"x").unwrap();
        }
        let l = list_images(dir.path()).unwrap();
        let names: Vec<_> = l
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.png", "b.jpg"]);
        assert!(list_images(&dir.path().join("missing")).is_err());
    }
}
