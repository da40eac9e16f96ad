//! The Cornell rectangle metric: top-1 grasp accuracy.

use crate::select::{Selection, index_predictions};
use crate::{EvalError, IouKind, RectMetric};
use mtgrasp_data::Dataset;
use mtgrasp_geometry::{GraspRect, Point};
use mtgrasp_scene::PredictionRecord;
use mtgrasp_scene::predictions::corner_points;
use serde::{Deserialize, Serialize};

/// Options of the Cornell evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CornellOptions {
    /// Thresholds and IoU kind of the rectangle metric.
    pub metric: RectMetric,
    /// How many of the best predicted grasps may match (an image is correct when any of
    /// its first `top_k` grasps matches). The field's protocol, and the default, is 1;
    /// GG-CNN / GR-ConvNet expose the same knob as `--n-grasps` (default 1 there too).
    pub top_k: usize,
}

impl Default for CornellOptions {
    fn default() -> Self {
        Self {
            metric: RectMetric::default(),
            top_k: 1,
        }
    }
}

impl CornellOptions {
    /// The GR-ConvNet / GG-CNN variant ([`IouKind::Raster`]): their pixel-raster rule,
    /// thresholds unchanged.
    pub fn raster() -> Self {
        Self {
            metric: RectMetric {
                iou: IouKind::Raster,
                ..RectMetric::default()
            },
            ..Self::default()
        }
    }
}

/// The outcome for one image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CornellImageResult {
    /// Sample id.
    pub image: String,
    /// Whether the image counts as correctly predicted.
    pub correct: bool,
    /// Whether the predictions file has a record for this image.
    pub has_record: bool,
    /// How many predicted grasps were scored (at most `top_k`; 0 = counted wrong).
    pub grasps_scored: usize,
    /// Positive ground-truth rectangles of the image.
    pub positives: usize,
    /// Rank (0 = best) of the first scored grasp that matched.
    pub matched_rank: Option<usize>,
    /// Index (among the image's positive rectangles, in file order) of the first
    /// rectangle the matching grasp matched.
    pub matched_ground_truth: Option<usize>,
    /// Highest IoU of the deciding grasp (the matching one, else the best-scored one)
    /// with any positive rectangle, whatever the angle; `None` without grasp or positives.
    pub best_iou: Option<f64>,
    /// Angle difference (degrees, modulo 180, in `[0, 90]`) between the deciding grasp
    /// and the positive rectangle of [`CornellImageResult::best_iou`].
    pub angle_diff_deg: Option<f64>,
}

/// Result of a Cornell evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CornellReport {
    /// Correct images / scored images.
    pub accuracy: f64,
    /// Images counted correct.
    pub correct: usize,
    /// Images scored.
    pub images: usize,
    /// Scored images without a record in the predictions file (counted wrong).
    pub missing_predictions: usize,
    /// Scored images whose record has no grasp (counted wrong).
    pub empty_predictions: usize,
    /// Scored images without any positive rectangle (counted wrong: nothing can match).
    pub images_without_positives: usize,
    /// Records whose image is not in the data set at all (ignored; worth a warning).
    pub unknown_images: Vec<String>,
    /// The options used.
    pub options: CornellOptions,
    /// One entry per scored image, in the data set's sample order.
    pub per_image: Vec<CornellImageResult>,
}

/// Scores Cornell-style predictions: for each selected image, its first `top_k` grasps
/// (the file lists them best first) against every positive rectangle of the image. An
/// image is correct when one of those grasps matches one positive rectangle under
/// `options.metric` ([`RectMetric::compare_corners`]: with the exact IoU both rectangles
/// are rebuilt from their corners first; with [`IouKind::Raster`] the corners are filled as
/// GR-ConvNet's evaluation fills them).
///
/// `only`: score just these sample ids (a split's test fold); `None` scores every sample.
/// Records for samples outside the selection are ignored; records for images the data set
/// does not have are listed in [`CornellReport::unknown_images`].
pub fn evaluate_cornell(
    dataset: &Dataset,
    predictions: &[PredictionRecord],
    options: &CornellOptions,
    only: Option<&[String]>,
) -> Result<CornellReport, EvalError> {
    options.metric.validate()?;
    if options.top_k == 0 {
        return Err(EvalError::InvalidOptions("top_k must be at least 1".into()));
    }
    let selection = Selection::new(dataset, only)?;
    let (by_image, unknown_images) = index_predictions(dataset, predictions);
    let metric = &options.metric;

    let mut per_image = Vec::with_capacity(selection.len());
    let (mut missing, mut empty, mut no_positives) = (0, 0, 0);
    for sample in selection.samples() {
        // corners of the positive rectangles the reference can rebuild (finite ones)
        let positives: Vec<[Point; 4]> = sample
            .positive_grasps()
            .filter(|g| g.rect().is_ok())
            .map(|g| g.corners)
            .collect();
        let record = by_image.get(sample.id.as_str());
        let grasps: Vec<[Point; 4]> = record
            .map(|r| {
                r.grasps
                    .iter()
                    .take(options.top_k)
                    .map(|g| corner_points(&g.corners))
                    .filter(|c| GraspRect::from_corners(c).is_ok())
                    .collect()
            })
            .unwrap_or_default();
        match record {
            None => missing += 1,
            Some(r) if r.grasps.is_empty() => empty += 1,
            Some(_) => {}
        }
        if positives.is_empty() {
            no_positives += 1;
        }

        // the first scored grasp that matches, and which positive it matches
        let matched = grasps.iter().enumerate().find_map(|(rank, g)| {
            positives
                .iter()
                .position(|p| metric.matches_corners(g, p))
                .map(|gt| (rank, gt))
        });
        let deciding = grasps.get(matched.map_or(0, |(rank, _)| rank));
        let mut best: Option<(f64, f64)> = None;
        if let Some(g) = deciding {
            for p in &positives {
                let c = metric.compare_corners(g, p);
                if best.is_none_or(|(iou, _)| c.iou > iou) {
                    best = Some((c.iou, c.angle_diff_deg));
                }
            }
        }
        per_image.push(CornellImageResult {
            image: sample.id.clone(),
            correct: matched.is_some(),
            has_record: record.is_some(),
            grasps_scored: grasps.len(),
            positives: positives.len(),
            matched_rank: matched.map(|(r, _)| r),
            matched_ground_truth: matched.map(|(_, g)| g),
            best_iou: best.map(|(iou, _)| iou),
            angle_diff_deg: best.map(|(_, a)| a),
        });
    }
    let correct = per_image.iter().filter(|r| r.correct).count();
    let images = per_image.len();
    Ok(CornellReport {
        accuracy: correct as f64 / images as f64,
        correct,
        images,
        missing_predictions: missing,
        empty_predictions: empty,
        images_without_positives: no_positives,
        unknown_images,
        options: *options,
        per_image,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_data::{DatasetFormat, GraspAnn, Sample};
    use mtgrasp_scene::PredGrasp;
    use mtgrasp_scene::predictions::corners_of;

    fn sample(id: &str, positives: &[GraspRect], negatives: &[GraspRect]) -> Sample {
        let ann = |r: &GraspRect, positive| GraspAnn {
            corners: r.corners(),
            object: None,
            positive,
        };
        Sample {
            id: id.into(),
            image_path: format!("{id}r.png").into(),
            depth_path: None,
            size: Some((640, 480)),
            objects: vec![],
            grasps: positives
                .iter()
                .map(|r| ann(r, true))
                .chain(negatives.iter().map(|r| ann(r, false)))
                .collect(),
            object_key: None,
        }
    }

    fn record(id: &str, grasps: &[GraspRect]) -> PredictionRecord {
        PredictionRecord {
            image: id.into(),
            grasps: grasps
                .iter()
                .enumerate()
                .map(|(i, r)| PredGrasp {
                    corners: corners_of(r),
                    score: 1.0 - i as f32 * 0.1,
                    class: None,
                })
                .collect(),
            ..Default::default()
        }
    }

    fn dataset(samples: Vec<Sample>) -> Dataset {
        Dataset {
            format: DatasetFormat::Cornell,
            root: "cornell".into(),
            classes: vec![],
            samples,
        }
    }

    #[test]
    fn top1_against_any_positive() {
        let a = GraspRect::new(100.0, 100.0, 60.0, 20.0, 0.2);
        let b = GraspRect::new(300.0, 200.0, 50.0, 25.0, 1.2);
        let far = a.translated(200.0, 0.0);
        let ds = dataset(vec![
            sample("pcd0100", &[a, b], &[]),
            sample("pcd0101", &[a], &[]),
            sample("pcd0102", &[a], &[]),
            sample("pcd0103", &[a], &[]),
            sample("pcd0104", &[], &[a]),
        ]);
        let preds = vec![
            // matches the second positive
            record("pcd0100", &[b.translated(2.0, 1.0)]),
            // best grasp is wrong, second is right: wrong with top-1
            record("pcd0101", &[far, a]),
            // no grasp at all
            record("pcd0102", &[]),
            // pcd0103: no record
            // only a negative rectangle: nothing can match
            record("pcd0104", &[a]),
            record("pcd9999", &[a]),
        ];
        let r = evaluate_cornell(&ds, &preds, &CornellOptions::default(), None).unwrap();
        let correct: Vec<bool> = r.per_image.iter().map(|i| i.correct).collect();
        assert_eq!(correct, vec![true, false, false, false, false]);
        assert_eq!((r.correct, r.images), (1, 5));
        assert!((r.accuracy - 0.2).abs() < 1e-12);
        assert_eq!(r.missing_predictions, 1);
        assert_eq!(r.empty_predictions, 1);
        assert_eq!(r.images_without_positives, 1);
        assert_eq!(r.unknown_images, vec!["pcd9999".to_string()]);
        let first = &r.per_image[0];
        assert_eq!(first.matched_ground_truth, Some(1));
        assert_eq!(first.matched_rank, Some(0));
        assert!(first.best_iou.unwrap() > 0.8);
        assert!(first.angle_diff_deg.unwrap() < 1e-9);
        // the wrong image reports the best-scored grasp's best overlap: none
        assert_eq!(r.per_image[1].best_iou, Some(0.0));
        assert!(!r.per_image[3].has_record && r.per_image[3].best_iou.is_none());

        // top-2 lets pcd0101's second grasp count
        let top2 = CornellOptions {
            top_k: 2,
            ..CornellOptions::default()
        };
        let r = evaluate_cornell(&ds, &preds, &top2, None).unwrap();
        assert!(r.per_image[1].correct);
        assert_eq!(r.per_image[1].matched_rank, Some(1));
        assert_eq!(r.correct, 2);
    }

    #[test]
    fn selection_and_errors() {
        let a = GraspRect::new(100.0, 100.0, 60.0, 20.0, 0.2);
        let ds = dataset(vec![
            sample("pcd0100", &[a], &[]),
            sample("pcd0101", &[a], &[]),
        ]);
        let preds = vec![record("pcd0100", &[a]), record("pcd0101", &[a])];
        let only = vec!["pcd0101".to_string()];
        let r = evaluate_cornell(&ds, &preds, &CornellOptions::default(), Some(&only)).unwrap();
        assert_eq!(r.images, 1);
        assert_eq!(r.per_image[0].image, "pcd0101");
        assert!(r.unknown_images.is_empty());
        let bad = vec!["pcd0999".to_string()];
        assert_eq!(
            evaluate_cornell(&ds, &preds, &CornellOptions::default(), Some(&bad)),
            Err(EvalError::UnknownImage("pcd0999".into()))
        );
        assert_eq!(
            evaluate_cornell(&ds, &preds, &CornellOptions::default(), Some(&[])),
            Err(EvalError::NothingToScore)
        );
        let zero = CornellOptions {
            top_k: 0,
            ..CornellOptions::default()
        };
        assert!(evaluate_cornell(&ds, &preds, &zero, None).is_err());
    }

    #[test]
    fn raster_variant_changes_only_the_iou() {
        // a 12x4 rectangle and one shifted by 6.5 px: exact IoU 5.5*4 / (48 + 48 - 22) =
        // 0.297; on the lattice 65 and 60 points sharing 30: 30/95 = 0.316 -> both match
        // at 0.25; at 0.298 only the raster one does.
        let gt = GraspRect::new(50.0, 50.0, 12.0, 4.0, 0.0);
        let pred = gt.translated(6.5, 0.0);
        let ds = dataset(vec![sample("pcd0100", &[gt], &[])]);
        let preds = vec![record("pcd0100", &[pred])];
        let mut exact = CornellOptions::default();
        exact.metric.iou_threshold = 0.298;
        let mut raster = CornellOptions::raster();
        raster.metric.iou_threshold = 0.298;
        assert!(
            !evaluate_cornell(&ds, &preds, &exact, None)
                .unwrap()
                .per_image[0]
                .correct
        );
        assert!(
            evaluate_cornell(&ds, &preds, &raster, None)
                .unwrap()
                .per_image[0]
                .correct
        );
    }
}
