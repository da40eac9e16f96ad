//! `mtgrasp calibrate`: choose a pile network's relation threshold and object-score gate
//! on validation piles, and write them as the `calibration.toml` that travels with its
//! weights (`mtgrasp_infer::calibration`).
//!
//! The network runs once an image; the post-processing (relations at each CC threshold)
//! and the relation metrics (at each gate) are then swept over those detections. The pair
//! with the best image accuracy (IA) wins, ties to the higher OR + OP, then to the higher
//! thresholds; the reference pair (0.5, 0.5) is scored beside it.

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mtgrasp_data::outputs::OutputPlan;
use mtgrasp_data::{Dataset, DatasetFormat};
use mtgrasp_eval::{ApMethod, VmrdOptions, evaluate_vmrd};
use mtgrasp_infer::Predictor;
use mtgrasp_infer::calibration::{Calibration, ChosenOn};
use mtgrasp_infer::files::load_colour;
use mtgrasp_model::Detections;
use mtgrasp_scene::{PostprocessConfig, PredictionRecord, postprocess};
use std::path::PathBuf;
use std::process::ExitCode;

/// The CC thresholds tried: 0.05 to 0.95 in steps of 0.05.
const RELATION_THRESHOLDS: [f32; 19] = [
    0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85,
    0.9, 0.95,
];
/// The object-score gates tried: 0.05 to 0.5 in steps of 0.05.
const GATES: [f32; 10] = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5];
/// The reference rules: a CC class counts above 0.5, relations use detections above 0.5.
const REFERENCE: (f32, f32) = (0.5, 0.5);
/// The grasp gate written: the post-processing's own grasp threshold, so that an object
/// the planner acts on is grasped with its best paired grasp however low it scores (in the
/// loop an object without a grasp is a failed move anyway; measured in sim-bench on a
/// tuning seed, docs/RESULTS.md).
const GRASP_GATE: f32 = 0.01;
/// At most this many images (`--max-images`' bound).
const MAX_IMAGES: usize = 100_000;

/// Arguments of `mtgrasp calibrate`.
#[derive(Args)]
pub struct CalibrateArgs {
    /// Validation piles, VMRD layout (e.g. `mtgrasp synth vmrd --bench-piles` with a
    /// seed no training or test set used).
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Score only the images of `ImageSets/Main/NAME.txt`; default: every image.
    #[arg(long, value_name = "NAME")]
    pub image_set: Option<String>,
    /// Trained weights (file, checkpoint folder or run folder); default: the built-in
    /// pile model.
    #[arg(long, value_name = "PATH")]
    pub weights: Option<PathBuf>,
    /// Where to write the calibration (to travel with the weights, `calibration.toml` in
    /// the weights' folder).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Replace an existing --out file.
    #[arg(long)]
    pub force: bool,
    /// Use at most this many images (1 to 100000), in data-set order.
    #[arg(long, value_name = "N", default_value_t = 2000)]
    pub max_images: usize,
    /// burn backend (flex, or a GPU build's devices).
    #[arg(long, default_value = "flex")]
    pub device: String,
}

/// OR / OP / IA of one (relation threshold, gate) pair.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Scored {
    relation: f32,
    gate: f32,
    or: f64,
    op: f64,
    ia: f64,
}

/// The winner: best IA, then best OR + OP, then the higher gate and relation threshold
/// (the more conservative pair).
fn choose(scored: &[Scored]) -> Option<Scored> {
    scored.iter().copied().max_by(|a, b| {
        a.ia.total_cmp(&b.ia)
            .then((a.or + a.op).total_cmp(&(b.or + b.op)))
            .then(a.gate.total_cmp(&b.gate))
            .then(a.relation.total_cmp(&b.relation))
    })
}

/// The records of every image at one relation threshold.
fn records_at(
    detections: &[(String, Detections)],
    classes: &[String],
    relation: f32,
) -> anyhow::Result<Vec<PredictionRecord>> {
    let cfg = PostprocessConfig {
        relation_score_threshold: relation,
        ..PostprocessConfig::default()
    };
    detections
        .iter()
        .map(|(id, d)| {
            let scene = postprocess(&d.objects, &d.grasps, classes, &cfg)
                .with_context(|| format!("post-processing image {id}"))?;
            Ok(scene.to_record(id))
        })
        .collect()
}

/// One forward pass an image, behind a progress bar: each image's id and detections.
fn detect_all(
    predictor: &Predictor,
    samples: &[&mtgrasp_data::Sample],
) -> anyhow::Result<Vec<(String, Detections)>> {
    let bar = ProgressBar::new(samples.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} images, {per_sec}, ETA {eta}",
        )?
        .progress_chars("=> "),
    );
    bar.set_prefix("network");
    let mut detections = Vec::with_capacity(samples.len());
    for s in samples {
        let (rgb, _) = load_colour(&s.image_path)?;
        let d = predictor
            .detect(&rgb, None)
            .with_context(|| format!("{}", s.image_path.display()))?;
        detections.push((s.id.clone(), d));
        bar.inc(1);
    }
    bar.finish_and_clear();

    Ok(detections)
}

/// Post-processes at each relation threshold and scores relations at each gate; also
/// returns the reference pair's scores.
fn sweep(
    dataset: &Dataset,
    detections: &[(String, Detections)],
    classes: &[String],
    ids: &[String],
) -> anyhow::Result<(Vec<Scored>, Scored)> {
    let mut scored = Vec::new();
    let mut reference = None;
    let bar = ProgressBar::new(RELATION_THRESHOLDS.len() as u64);
    bar.set_style(ProgressStyle::with_template(
        "{prefix} [{bar:30}] {pos}/{len} relation thresholds, ETA {eta}",
    )?);
    bar.set_prefix("sweep");
    for &relation in &RELATION_THRESHOLDS {
        let records = records_at(detections, classes, relation)?;
        for &gate in &GATES {
            let options = VmrdOptions {
                relation_min_score: gate,
                grasp_ap: ApMethod::AllPoint,
                ..VmrdOptions::default()
            };
            let r = evaluate_vmrd(dataset, &records, &options, Some(ids))?;
            let s = Scored {
                relation,
                gate,
                or: r.or,
                op: r.op,
                ia: r.ia,
            };
            if (relation, gate) == REFERENCE {
                reference = Some(s);
            }
            scored.push(s);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let reference = reference.context("the reference pair was not scored")?;
    Ok((scored, reference))
}

/// The five best pairs, the reference and the chosen one.
fn print_table(
    a: &CalibrateArgs,
    images: usize,
    scored: &[Scored],
    reference: &Scored,
    best: &Scored,
) {
    println!(
        "calibration on {} images of {}{}:",
        images,
        a.data.display(),
        a.image_set
            .as_ref()
            .map(|s| format!(" (image set {s})"))
            .unwrap_or_default()
    );
    println!(
        "  {:<34}{:>8}{:>8}{:>8}",
        "relation threshold / gate", "OR", "OP", "IA"
    );
    let mut top = scored.to_vec();
    top.sort_by(|a, b| {
        b.ia.total_cmp(&a.ia)
            .then((b.or + b.op).total_cmp(&(a.or + a.op)))
    });
    let row = |label: String, s: &Scored| {
        println!(
            "  {label:<34}{:>7.1}%{:>7.1}%{:>7.1}%",
            100.0 * s.or,
            100.0 * s.op,
            100.0 * s.ia
        )
    };
    for s in top.iter().take(5) {
        row(format!("{:.2} / {:.2}", s.relation, s.gate), s);
    }
    row("reference 0.50 / 0.50".into(), reference);
    row(
        format!("chosen {:.2} / {:.2}", best.relation, best.gate),
        best,
    );
}

/// Runs the subcommand.
pub fn run(a: CalibrateArgs) -> anyhow::Result<ExitCode> {
    if !(1..=MAX_IMAGES).contains(&a.max_images) {
        bail!(
            "--max-images must be 1 to {MAX_IMAGES}, got {}",
            a.max_images
        );
    }
    let (weights, note) = super::weights_or_builtin_note(
        a.weights.clone(),
        mtgrasp_infer::BuiltinModel::VmrdSim,
        Some("calibration is for pile networks"),
    )?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    let file = mtgrasp_infer::weights::resolve_weights(&weights)
        .with_context(|| format!("--weights {}", weights.display()))?;
    // The one output rule (mtgrasp_data::outputs): never an input, an existing file only
    // with --force.
    OutputPlan::new("calibrate", a.force)
        .input("--weights", &file)
        .input("--data", &a.data)
        .file(&a.out)
        .check()?;
    let dataset = Dataset::load_as(&a.data, DatasetFormat::Vmrd)?;
    let only = match &a.image_set {
        Some(name) => Some(mtgrasp_data::vmrd::read_image_set(&a.data, name)?),
        None => None,
    };
    let device = mtgrasp_model::device_from_name(&a.device)?;
    let (predictor, file) = Predictor::load(&file, device, PostprocessConfig::default())
        .with_context(|| format!("loading --weights {}", weights.display()))?;
    let classes = predictor.config().classes.clone();
    if classes.is_empty() {
        bail!(
            "{}: a grasp-only network (no object classes) has no relations to calibrate",
            file.display()
        );
    }
    let samples: Vec<_> = dataset
        .samples
        .iter()
        .filter(|s| only.as_ref().is_none_or(|ids| ids.contains(&s.id)))
        .take(a.max_images)
        .collect();
    if samples.is_empty() {
        bail!("{}: no image to calibrate on", a.data.display());
    }
    let chosen_ids: Vec<String> = samples.iter().map(|s| s.id.clone()).collect();

    let detections = detect_all(&predictor, &samples)?;
    let (scored, reference) = sweep(&dataset, &detections, &classes, &chosen_ids)?;
    let best = choose(&scored).context("nothing scored")?;

    print_table(&a, samples.len(), &scored, &reference, &best);
    let calibration = Calibration {
        relation_score_threshold: best.relation,
        min_score: best.gate,
        grasp_min_score: Some(GRASP_GATE),
        chosen_on: Some(ChosenOn {
            data: a.data.display().to_string(),
            image_set: a.image_set.clone(),
            images: samples.len(),
            criterion: "IA, then OR + OP, then the higher thresholds".into(),
            or: best.or,
            op: best.op,
            ia: best.ia,
            reference_or: reference.or,
            reference_op: reference.op,
            reference_ia: reference.ia,
        }),
    };
    let header = format!(
        "The decision thresholds of {} (mtgrasp calibrate --data {}{} --weights {}).\n\
         Loading these weights applies relation_score_threshold; commands that plan with\n\
         them take min_score as their --min-score default.",
        file.display(),
        a.data.display(),
        a.image_set
            .as_ref()
            .map(|s| format!(" --image-set {s}"))
            .unwrap_or_default(),
        weights.display()
    );
    let text = calibration.to_toml(&header).map_err(anyhow::Error::msg)?;
    mtgrasp_data::atomic::write_atomic_bytes(&a.out, text.as_bytes())?;
    println!("wrote {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(relation: f32, gate: f32, or: f64, op: f64, ia: f64) -> Scored {
        Scored {
            relation,
            gate,
            or,
            op,
            ia,
        }
    }

    #[test]
    fn the_best_image_accuracy_wins_then_recall_and_precision_then_caution() {
        let a = s(0.3, 0.1, 0.5, 0.5, 0.2);
        let b = s(0.4, 0.2, 0.4, 0.4, 0.3);
        assert_eq!(choose(&[a, b]), Some(b));
        let c = s(0.4, 0.2, 0.6, 0.5, 0.3);
        assert_eq!(choose(&[a, b, c]), Some(c));
        let d = s(0.5, 0.2, 0.6, 0.5, 0.3);
        assert_eq!(choose(&[c, d]), Some(d));
        let e = s(0.1, 0.3, 0.6, 0.5, 0.3);
        assert_eq!(choose(&[d, e]), Some(e));
        assert_eq!(choose(&[]), None);
    }

    #[test]
    fn the_grids_hold_the_reference_pair() {
        assert!(RELATION_THRESHOLDS.contains(&REFERENCE.0));
        assert!(GATES.contains(&REFERENCE.1));
    }
}
