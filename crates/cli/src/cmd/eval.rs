//! `mtgrasp eval cornell|vmrd`: score a predictions file against a data set.

use anyhow::Context;
use clap::{Args, Subcommand};
use mtgrasp_data::split::Split;
use mtgrasp_data::{Dataset, DatasetFormat};
use mtgrasp_eval::{
    ApMethod, CornellOptions, CornellReport, IouKind, RectMetric, VmrdOptions, VmrdReport,
    evaluate_cornell, evaluate_vmrd,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Evaluation subcommands.
#[derive(Subcommand)]
pub enum EvalCommand {
    /// Cornell rectangle metric: top-1 grasp accuracy (IoU > 0.25, angle < 30 degrees).
    Cornell(CornellArgs),
    /// VMRD: mAP with grasp, detection mAP and relation OR / OP / IA.
    Vmrd(VmrdArgs),
}

/// Arguments of `mtgrasp eval cornell`.
#[derive(Args)]
pub struct CornellArgs {
    /// Cornell data set folder.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Predictions file (JSON Lines, one record per image).
    #[arg(long, value_name = "FILE")]
    pub pred: PathBuf,
    /// Split file (`fold<TAB>id` lines, as `mtgrasp` writes them): score only one fold's
    /// test images.
    #[arg(long, value_name = "FILE", requires = "fold")]
    pub split_file: Option<PathBuf>,
    /// The fold of `--split-file` whose test images are scored (0-based).
    #[arg(long, value_name = "K", requires = "split_file")]
    pub fold: Option<usize>,
    /// Jaccard index a grasp must exceed.
    #[arg(value_parser = crate::cmd::number_f64, long, value_name = "T", default_value_t = 0.25)]
    pub iou: f64,
    /// Angle difference (degrees, modulo 180) a grasp must stay under.
    #[arg(value_parser = crate::cmd::number_f64, long, value_name = "DEG", default_value_t = 30.0)]
    pub angle: f64,
    /// Pixel-raster IoU as GG-CNN / GR-ConvNet compute it (default: exact polygon IoU).
    #[arg(long)]
    pub raster_iou: bool,
    /// Count an image correct if any of its first K grasps matches (the protocol: 1).
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub top_k: usize,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `mtgrasp eval vmrd`. The defaults are the reference code's rules.
#[derive(Args)]
pub struct VmrdArgs {
    /// VMRD-format data set folder.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Predictions file (JSON Lines, one record per image).
    #[arg(long, value_name = "FILE")]
    pub pred: PathBuf,
    /// Score only the images of `ImageSets/Main/NAME.txt` (e.g. `test`); default: all.
    #[arg(long, value_name = "NAME")]
    pub image_set: Option<String>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// mAPg: the first detection whose box matches takes the object even when its grasp
    /// is wrong (reference: such a detection is skipped).
    #[arg(long)]
    pub consume_on_box_match: bool,
    /// mAPg: count every ground-truth object (reference: only in images where its class
    /// was detected).
    #[arg(long)]
    pub count_all_ground_truth: bool,
    /// mAPg: leave out classes that have no object in the scored images (reference: every
    /// class of the list counts, AP 0 if never detected).
    #[arg(long)]
    pub skip_classes_without_ground_truth: bool,
    /// mAPg: an object without grasp labels is matched by its box alone (reference: never).
    #[arg(long)]
    pub box_only_for_objects_without_grasps: bool,
    /// Ignore detections scoring at or below this (mAPg and detection mAP).
    #[arg(value_parser = crate::cmd::number_f32, long, value_name = "S", default_value_t = 0.01)]
    pub min_score: f32,
    /// Keep at most this many detections an image.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub max_per_image: usize,
    /// Box IoU (VOC "+1" convention) a detection must exceed.
    #[arg(value_parser = crate::cmd::number_f64, long, value_name = "T", default_value_t = 0.5)]
    pub box_iou: f64,
    /// Grasp Jaccard index a grasp must exceed.
    #[arg(value_parser = crate::cmd::number_f64, long, value_name = "T", default_value_t = 0.25)]
    pub grasp_iou: f64,
    /// Grasp angle difference (degrees, modulo 180) to stay under.
    #[arg(value_parser = crate::cmd::number_f64, long, value_name = "DEG", default_value_t = 30.0)]
    pub angle: f64,
    /// Pixel-raster grasp IoU (default: exact polygon IoU, as the reference).
    #[arg(long)]
    pub raster_iou: bool,
    /// Detection mAP with the all-point AP (reference: VOC07 11-point).
    #[arg(long)]
    pub od_all_point: bool,
    /// Relations use detections scoring above this.
    #[arg(value_parser = crate::cmd::number_f32, long, value_name = "S", default_value_t = 0.5)]
    pub relation_min_score: f32,
}

/// Runs an eval subcommand.
pub fn run(c: EvalCommand) -> anyhow::Result<ExitCode> {
    match c {
        EvalCommand::Cornell(a) => run_cornell(a),
        EvalCommand::Vmrd(a) => run_vmrd(a),
    }
}

fn iou_kind(raster: bool) -> IouKind {
    if raster {
        IouKind::Raster
    } else {
        IouKind::Exact
    }
}

fn read_predictions(path: &Path) -> anyhow::Result<Vec<mtgrasp_scene::PredictionRecord>> {
    Ok(mtgrasp_scene::read_predictions(path)?)
}

fn warn_unknown(unknown: &[String]) {
    if unknown.is_empty() {
        return;
    }
    const SHOWN: usize = 10;
    let mut list = unknown[..unknown.len().min(SHOWN)].join(", ");
    if unknown.len() > SHOWN {
        list.push_str(&format!(", ... ({} more)", unknown.len() - SHOWN));
    }
    eprintln!(
        "warning: the predictions file has records for {} image(s) that the data set does not have (ignored): {list}",
        unknown.len()
    );
}

fn print_json(value: &impl serde::Serialize) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string(value)?);
    Ok(())
}

/// A fraction as a percentage, or `-` when undefined.
fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{:.2} %", 100.0 * v))
}

fn run_cornell(a: CornellArgs) -> anyhow::Result<ExitCode> {
    let dataset = Dataset::load_as(&a.data, DatasetFormat::Cornell)?;
    let predictions = read_predictions(&a.pred)?;
    let only: Option<Vec<String>> = match (&a.split_file, a.fold) {
        (Some(file), Some(fold)) => {
            let split = Split::read(file)?;
            let ids = split
                .test_ids(fold)
                .with_context(|| format!("{}", file.display()))?;
            Some(ids.to_vec())
        }
        _ => None,
    };
    let options = CornellOptions {
        metric: RectMetric {
            iou_threshold: a.iou,
            angle_threshold_deg: a.angle,
            iou: iou_kind(a.raster_iou),
        },
        top_k: a.top_k,
    };
    let report =
        evaluate_cornell(&dataset, &predictions, &options, only.as_deref()).with_context(|| {
            format!(
                "evaluating {} against {}",
                a.pred.display(),
                a.data.display()
            )
        })?;
    warn_unknown(&report.unknown_images);
    if a.json {
        print_json(&report)?;
    } else {
        print!("{}", cornell_table(&report, a.fold));
    }
    Ok(ExitCode::SUCCESS)
}

fn cornell_table(r: &CornellReport, fold: Option<usize>) -> String {
    let m = &r.options.metric;
    let mut s = format!(
        "Cornell rectangle metric: IoU > {} ({}), angle < {} degrees, top-{}{}\n",
        m.iou_threshold,
        match m.iou {
            IouKind::Exact => "exact polygon",
            IouKind::Raster => "pixel raster",
        },
        m.angle_threshold_deg,
        r.options.top_k,
        fold.map(|k| format!(", test images of fold {k}"))
            .unwrap_or_default()
    );
    let rows = [
        ("images scored", r.images.to_string()),
        ("correct", r.correct.to_string()),
        ("accuracy", pct(Some(r.accuracy))),
        ("no prediction record", r.missing_predictions.to_string()),
        ("record without grasps", r.empty_predictions.to_string()),
        (
            "no positive rectangle",
            r.images_without_positives.to_string(),
        ),
    ];
    for (k, v) in rows {
        s.push_str(&format!("  {k:<24}{v:>10}\n"));
    }
    let wrong: Vec<_> = r.per_image.iter().filter(|i| !i.correct).collect();
    if !wrong.is_empty() {
        s.push_str("wrong images (best IoU of the top grasp, its angle difference):\n");
        const SHOWN: usize = 20;
        for w in wrong.iter().take(SHOWN) {
            let detail = match (w.has_record, w.grasps_scored, w.best_iou, w.angle_diff_deg) {
                (false, _, _, _) => "no prediction".to_string(),
                (true, 0, _, _) => "no grasp predicted".to_string(),
                (_, _, Some(iou), Some(angle)) => format!("IoU {iou:.3}, {angle:.1} deg"),
                _ => "no positive rectangle".to_string(),
            };
            s.push_str(&format!("  {:<12}{detail}\n", w.image));
        }
        if wrong.len() > SHOWN {
            s.push_str(&format!(
                "  ... {} more (use --json)\n",
                wrong.len() - SHOWN
            ));
        }
    }
    s
}

fn run_vmrd(a: VmrdArgs) -> anyhow::Result<ExitCode> {
    let dataset = Dataset::load_as(&a.data, DatasetFormat::Vmrd)?;
    let predictions = read_predictions(&a.pred)?;
    let only = match &a.image_set {
        Some(name) => Some(mtgrasp_data::vmrd::read_image_set(&a.data, name)?),
        None => None,
    };
    let options = VmrdOptions {
        min_score: a.min_score,
        max_per_image: a.max_per_image,
        box_iou_threshold: a.box_iou,
        grasp: RectMetric {
            iou_threshold: a.grasp_iou,
            angle_threshold_deg: a.angle,
            iou: iou_kind(a.raster_iou),
        },
        consume_on_box_match: a.consume_on_box_match,
        count_all_ground_truth: a.count_all_ground_truth,
        skip_classes_without_ground_truth: a.skip_classes_without_ground_truth,
        box_only_for_objects_without_grasps: a.box_only_for_objects_without_grasps,
        grasp_ap: ApMethod::AllPoint,
        od_ap: if a.od_all_point {
            ApMethod::AllPoint
        } else {
            ApMethod::Voc07ElevenPoint
        },
        relation_min_score: a.relation_min_score,
    };
    let report =
        evaluate_vmrd(&dataset, &predictions, &options, only.as_deref()).with_context(|| {
            format!(
                "evaluating {} against {}",
                a.pred.display(),
                a.data.display()
            )
        })?;
    warn_unknown(&report.unknown_images);
    if a.json {
        print_json(&report)?;
    } else {
        print!("{}", vmrd_table(&report));
    }
    Ok(ExitCode::SUCCESS)
}

fn ap_name(m: ApMethod) -> &'static str {
    match m {
        ApMethod::AllPoint => "all-point",
        ApMethod::Voc07ElevenPoint => "VOC07 11-point",
    }
}

fn vmrd_table(r: &VmrdReport) -> String {
    let o = &r.options;
    let mut s = format!(
        "VMRD evaluation: {} images ({} without predictions)\n",
        r.images, r.missing_predictions
    );
    s.push_str(&format!(
        "  {:<34}{:>10}\n  {:<34}{:>10}\n",
        format!("mAPg ({})", ap_name(o.grasp_ap)),
        pct(r.map_g),
        format!("detection mAP ({})", ap_name(o.od_ap)),
        pct(r.map_od),
    ));
    let rel = &r.relations;
    s.push_str(&format!(
        "  relations (score > {}): OR {}  OP {}  IA {}  ({} TP, {} FP, {} pairs)\n",
        o.relation_min_score,
        pct(Some(r.or)),
        pct(Some(r.op)),
        pct(Some(r.ia)),
        rel.true_positives,
        rel.false_positives,
        rel.ground_truth_pairs
    ));
    let quirks: Vec<&str> = [
        (o.consume_on_box_match, "consume-on-box-match"),
        (o.count_all_ground_truth, "count-all-ground-truth"),
        (
            o.skip_classes_without_ground_truth,
            "skip-classes-without-ground-truth",
        ),
        (
            o.box_only_for_objects_without_grasps,
            "box-only-for-objects-without-grasps",
        ),
    ]
    .into_iter()
    .filter_map(|(on, name)| on.then_some(name))
    .collect();
    s.push_str(&format!(
        "  rules: {}\n",
        if quirks.is_empty() {
            "reference".to_string()
        } else {
            quirks.join(", ")
        }
    ));
    s.push_str(&format!(
        "\n  {:<20}{:>6}{:>7}{:>8}{:>11}{:>11}\n",
        "class", "GT", "dets", "TP(g)", "AP_g", "AP_od"
    ));
    for c in &r.per_class {
        s.push_str(&format!(
            "  {:<20}{:>6}{:>7}{:>8}{:>11}{:>11}\n",
            c.class,
            c.ground_truth,
            c.detections,
            c.true_positives_g,
            pct(c.ap_g),
            pct(c.ap_od)
        ));
    }
    let absent = r
        .per_class
        .iter()
        .filter(|c| c.ground_truth == 0 && c.ap_g.is_some())
        .count();
    if absent > 0 {
        s.push_str(&format!(
            "  note: {absent} class(es) without ground truth in these images count as AP_g 0 \
             (reference rule); --skip-classes-without-ground-truth leaves them out\n"
        ));
    }
    s.push_str(&format!(
        "\n  relations by objects per image (detections scoring > {}):\n  {:<10}{:>8}{:>10}{:>11}{:>11}{:>11}\n",
        o.relation_min_score, "objects", "images", "correct", "OR", "OP", "IA"
    ));
    for c in &rel.by_object_count {
        let ratio = |a: usize, b: usize| (b > 0).then(|| a as f64 / b as f64);
        s.push_str(&format!(
            "  {:<10}{:>8}{:>10}{:>11}{:>11}{:>11}\n",
            c.objects,
            c.images,
            c.images_correct,
            pct(ratio(c.true_positives, c.ground_truth_pairs)),
            pct(ratio(
                c.true_positives,
                c.true_positives + c.false_positives
            )),
            pct(c.ia)
        ));
    }
    s
}
