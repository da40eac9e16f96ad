//! The VMRD metrics together: mAPg, OD mAP and relation OR / OP / IA.

use crate::grasp_ap::{GraspApOptions, grasp_average_precision};
use crate::od::od_average_precision;
use crate::relations::{RelationReport, evaluate_relations};
use crate::select::{Selection, index_predictions};
use crate::{ApMethod, EvalError, RectMetric};
use mtgrasp_data::{Dataset, Sample, class_index};
use mtgrasp_geometry::{BBox, GraspRect};
use mtgrasp_scene::PredictionRecord;
use mtgrasp_scene::predictions::corner_points;
use serde::{Deserialize, Serialize};

/// Options of the VMRD evaluation. [`Default`] is the reference code's behaviour
/// (Zhang et al.'s VMRN / multi-task grasp code, `vmrd.py` `evaluate_multigrasp_MRFPPI`,
/// `do_rel_single_image_eval` and `voc_eval.py`); every quirk of it is a named field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VmrdOptions {
    /// Detections scoring at or below this are ignored by mAPg and OD mAP (reference:
    /// 0.01). The predictions file is already post-processed (NMS); this filter and
    /// [`VmrdOptions::max_per_image`] are applied again here so that a file written with
    /// lower thresholds is scored the reference way.
    pub min_score: f32,
    /// At most this many detections an image, over all classes (reference: 100). As in
    /// Faster R-CNN's test code, when an image has more, those scoring at least the
    /// `max_per_image`-th best score are kept (ties at that score are all kept).
    pub max_per_image: usize,
    /// Box IoU (VOC "+1" convention) a detection must exceed to match a ground-truth box,
    /// for mAPg, OD mAP and relations (reference: 0.5).
    pub box_iou_threshold: f64,
    /// The rectangle metric a detection's grasp must meet against one of the object's
    /// ground-truth grasps (reference: IoU > 0.25, angle < 30 degrees, exact IoU).
    pub grasp: RectMetric,
    /// mAPg quirk (a). Reference (`false`): a detection whose box matches a ground-truth
    /// object but whose grasp fails stays unused, and the object keeps looking down the
    /// score list for a detection with a good box *and* a good grasp. `true`: the first
    /// (best-scored) unused detection whose box matches takes the object, and is a true
    /// positive only if its grasp is good (VOC-style one-to-one box matching).
    pub consume_on_box_match: bool,
    /// mAPg quirk (b). Reference (`false`): the ground-truth objects of a class are
    /// counted only in images with at least one detection of that class, so a class
    /// missed in some images is not penalised for them. `true`: every ground-truth object
    /// counts.
    pub count_all_ground_truth: bool,
    /// Reference (`false`): mAPg averages over every class of the data set's class list;
    /// a class never detected counts as AP 0 even when the scored images do not contain
    /// it. `true`: classes with no ground-truth object in the scored images are left out
    /// of mAPg (useful for data sets, e.g. simulated ones, that use a few of the 31
    /// classes).
    pub skip_classes_without_ground_truth: bool,
    /// The paper reports mAPg both ways for VMRD objects that have a box but no grasp
    /// label. Reference (`false`): such an object can never be matched (it still counts
    /// as ground truth). `true`: a matching box alone makes a true positive for it.
    pub box_only_for_objects_without_grasps: bool,
    /// AP method of mAPg (reference: all-point).
    pub grasp_ap: ApMethod,
    /// AP method of OD mAP (reference: VOC07 11-point, the VMRD imdb's `use07metric`).
    pub od_ap: ApMethod,
    /// Relations use detections scoring above this (reference: 0.5), in file order; the
    /// per-image cap does not apply to them.
    pub relation_min_score: f32,
}

impl Default for VmrdOptions {
    fn default() -> Self {
        Self {
            min_score: 0.01,
            max_per_image: 100,
            box_iou_threshold: 0.5,
            grasp: RectMetric::default(),
            consume_on_box_match: false,
            count_all_ground_truth: false,
            skip_classes_without_ground_truth: false,
            box_only_for_objects_without_grasps: false,
            grasp_ap: ApMethod::AllPoint,
            od_ap: ApMethod::Voc07ElevenPoint,
            relation_min_score: 0.5,
        }
    }
}

impl VmrdOptions {
    /// Checks that every threshold is a usable number.
    pub fn validate(&self) -> Result<(), EvalError> {
        self.grasp.validate()?;
        let bad = |what: &str, v: f64| {
            Err(EvalError::InvalidOptions(format!(
                "{what} must be a finite number in [0, 1), got {v}"
            )))
        };
        if !(self.box_iou_threshold.is_finite() && (0.0..1.0).contains(&self.box_iou_threshold)) {
            return bad("box IoU threshold", self.box_iou_threshold);
        }
        // Scores are probabilities: the same [0, 1] range as every other command's.
        let score = |what: &str, v: f32| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(EvalError::InvalidOptions(format!(
                    "{what} must be a score in [0, 1], got {v}"
                )))
            }
        };
        score("minimum score", self.min_score)?;
        score("relation minimum score", self.relation_min_score)?;
        if self.max_per_image == 0 {
            return Err(EvalError::InvalidOptions(
                "max_per_image must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// Per-class results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassResult {
    /// Class name.
    pub class: String,
    /// Ground-truth objects of the class in the scored images (difficult ones included).
    pub ground_truth: usize,
    /// Detections of the class that passed the score filter and the per-image cap.
    pub detections: usize,
    /// AP with grasp; `None` = undefined (detections but no counted ground truth, or
    /// skipped by [`VmrdOptions::skip_classes_without_ground_truth`]), left out of mAPg.
    pub ap_g: Option<f64>,
    /// Ground-truth objects counted by mAPg (see [`VmrdOptions::count_all_ground_truth`]).
    pub ground_truth_g: usize,
    /// Detections that were true positives for mAPg.
    pub true_positives_g: usize,
    /// Plain detection AP (VOC); `None` when the class has no non-difficult ground truth
    /// in the scored images (left out of OD mAP).
    pub ap_od: Option<f64>,
    /// Non-difficult ground-truth objects (VOC's `npos`).
    pub ground_truth_od: usize,
    /// Detections that were true positives for OD.
    pub true_positives_od: usize,
}

/// Result of a VMRD evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VmrdReport {
    /// mAP with grasp: mean of the defined per-class `ap_g`; `None` if none is defined.
    pub map_g: Option<f64>,
    /// Object detection mAP: mean of the defined per-class `ap_od`.
    pub map_od: Option<f64>,
    /// Relation object recall ([`RelationReport::or`]).
    pub or: f64,
    /// Relation object precision ([`RelationReport::op`]).
    pub op: f64,
    /// Relation image accuracy ([`RelationReport::ia`]).
    pub ia: f64,
    /// Images scored.
    pub images: usize,
    /// Scored images without a record in the predictions file (no detections).
    pub missing_predictions: usize,
    /// Records whose image is not in the data set (ignored; worth a warning).
    pub unknown_images: Vec<String>,
    /// Per class, in the data set's class order.
    pub per_class: Vec<ClassResult>,
    /// Relation counts, with the per-object-count breakdown.
    pub relations: RelationReport,
    /// The options used.
    pub options: VmrdOptions,
}

/// One predicted object as the metrics see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Detection {
    /// Index into the data set's classes.
    pub class: usize,
    /// Detection score.
    pub score: f32,
    /// Box, 0-based pixels.
    pub bbox: BBox,
    /// The paired grasp rebuilt from its corners, if any (and if finite).
    pub grasp: Option<GraspRect>,
    /// Index in the record's `objects`.
    pub index: usize,
}

/// A scored image: the sample and its predicted objects.
pub(crate) struct ImageData<'a> {
    pub sample: &'a Sample,
    pub record: Option<&'a PredictionRecord>,
    /// Every predicted object, in file order, classes resolved.
    pub objects: Vec<Detection>,
    /// The objects that pass `min_score` and `max_per_image`, best score first (stable:
    /// ties keep file order).
    pub detections: Vec<Detection>,
}

/// Resolves a record's objects against the data set's classes.
fn resolve(dataset: &Dataset, record: &PredictionRecord) -> Result<Vec<Detection>, EvalError> {
    record
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let class =
                class_index(&dataset.classes, &o.class).ok_or_else(|| EvalError::UnknownClass {
                    image: record.image.clone(),
                    object: i,
                    class: o.class.clone(),
                })?;
            let grasp = o
                .grasp
                .as_ref()
                .and_then(|g| GraspRect::from_corners(&corner_points(&g.corners)).ok());
            Ok(Detection {
                class,
                score: o.score,
                bbox: o.bbox(),
                grasp,
                index: i,
            })
        })
        .collect()
}

/// The score filter and the per-image cap, then best first.
fn filter_detections(objects: &[Detection], options: &VmrdOptions) -> Vec<Detection> {
    let mut kept: Vec<Detection> = objects
        .iter()
        .filter(|d| d.score > options.min_score)
        .copied()
        .collect();
    kept.sort_by(|a, b| b.score.total_cmp(&a.score));
    if kept.len() > options.max_per_image {
        let threshold = kept[options.max_per_image - 1].score;
        kept.retain(|d| d.score >= threshold);
    }
    kept
}

/// Mean of the defined values.
fn mean_defined(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values.flatten() {
        sum += v;
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// Scores VMRD-style predictions against a data set: mAPg, OD mAP and relations, with the
/// reference code's rules unless `options` says otherwise (see [`VmrdOptions`]).
///
/// `only`: score just these sample ids (e.g. the `test` image set); `None` scores every
/// sample. A sample without a record has no detections. A predicted class that is not in
/// `dataset.classes` is an error.
pub fn evaluate_vmrd(
    dataset: &Dataset,
    predictions: &[PredictionRecord],
    options: &VmrdOptions,
    only: Option<&[String]>,
) -> Result<VmrdReport, EvalError> {
    options.validate()?;
    let selection = Selection::new(dataset, only)?;
    let (by_image, unknown_images) = index_predictions(dataset, predictions);
    let mut images = Vec::with_capacity(selection.len());
    for sample in selection.samples() {
        let record = by_image.get(sample.id.as_str()).copied();
        let objects = match record {
            Some(r) => resolve(dataset, r)?,
            None => Vec::new(),
        };
        let detections = filter_detections(&objects, options);
        images.push(ImageData {
            sample,
            record,
            objects,
            detections,
        });
    }

    let grasp_options = GraspApOptions::from(options);
    let per_class: Vec<ClassResult> = dataset
        .classes
        .iter()
        .enumerate()
        .map(|(class, name)| {
            let g = grasp_average_precision(&images, class, &grasp_options);
            let od = od_average_precision(&images, class, options.box_iou_threshold, options.od_ap);
            let ground_truth = images
                .iter()
                .map(|im| {
                    im.sample
                        .objects
                        .iter()
                        .filter(|o| o.class == class)
                        .count()
                })
                .sum();
            let ap_g = if options.skip_classes_without_ground_truth && ground_truth == 0 {
                None
            } else {
                g.ap
            };
            ClassResult {
                class: name.clone(),
                ground_truth,
                detections: g.detections,
                ap_g,
                ground_truth_g: g.ground_truth,
                true_positives_g: g.true_positives,
                ap_od: od.ap,
                ground_truth_od: od.ground_truth,
                true_positives_od: od.true_positives,
            }
        })
        .collect();

    let relations = evaluate_relations(
        &images,
        options.box_iou_threshold,
        options.relation_min_score,
    );
    Ok(VmrdReport {
        map_g: mean_defined(per_class.iter().map(|c| c.ap_g)),
        map_od: mean_defined(per_class.iter().map(|c| c.ap_od)),
        or: relations.or,
        op: relations.op,
        ia: relations.ia,
        images: images.len(),
        missing_predictions: images.iter().filter(|i| i.record.is_none()).count(),
        unknown_images,
        per_class,
        relations,
        options: *options,
    })
}

#[cfg(test)]
pub(crate) mod test_util {
    //! Small hand-made VMRD scenes for the unit tests of the metric modules.
    use mtgrasp_data::{Dataset, DatasetFormat, GraspAnn, ObjectAnn, Sample};
    use mtgrasp_geometry::{BBox, GraspRect};
    use mtgrasp_scene::predictions::corners_of;
    use mtgrasp_scene::{PairedGrasp, PredObject, PredRelation, PredictionRecord};

    /// A ground-truth object: `(index, class, box, parents, children)`.
    pub fn object(index: u32, class: usize, b: [f64; 4]) -> ObjectAnn {
        ObjectAnn {
            index,
            class,
            bbox: BBox::new(b[0], b[1], b[2], b[3]),
            difficult: false,
            parents: vec![],
            children: vec![],
        }
    }

    /// The grasp at the centre of a box, 20 px opening, 10 px jaw, angle 0.
    pub fn centre_grasp(b: [f64; 4]) -> GraspRect {
        GraspRect::new((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0, 20.0, 10.0, 0.0)
    }

    /// A sample with these objects, each with its centre grasp.
    pub fn sample(id: &str, objects: Vec<ObjectAnn>) -> Sample {
        let grasps = objects
            .iter()
            .map(|o| GraspAnn {
                corners: centre_grasp([o.bbox.xmin, o.bbox.ymin, o.bbox.xmax, o.bbox.ymax])
                    .corners(),
                object: Some(o.index),
                positive: true,
            })
            .collect();
        Sample {
            id: id.into(),
            image_path: format!("JPEGImages/{id}.jpg").into(),
            depth_path: None,
            size: Some((640, 480)),
            objects,
            grasps,
            object_key: None,
        }
    }

    /// A data set over the classes "a", "b", "c".
    pub fn dataset(samples: Vec<Sample>) -> Dataset {
        Dataset {
            format: DatasetFormat::Vmrd,
            root: "vmrd".into(),
            classes: vec!["a".into(), "b".into(), "c".into()],
            samples,
        }
    }

    /// A predicted object with a grasp (`None` = no grasp).
    pub fn det(class: &str, score: f32, b: [f64; 4], grasp: Option<GraspRect>) -> PredObject {
        PredObject {
            bbox: b,
            class: class.into(),
            score,
            grasp: grasp.map(|g| PairedGrasp {
                corners: corners_of(&g),
                score: 0.9,
            }),
            children: vec![],
            parents: vec![],
        }
    }

    /// A record with these objects and relations `(parent, child)`.
    pub fn record(
        id: &str,
        objects: Vec<PredObject>,
        relations: &[(usize, usize)],
    ) -> PredictionRecord {
        PredictionRecord {
            image: id.into(),
            grasps: vec![],
            objects,
            relations: relations
                .iter()
                .map(|&(parent, child)| PredRelation {
                    parent,
                    child,
                    score: 0.9,
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::*;
    use super::*;

    const A: [f64; 4] = [10.0, 10.0, 109.0, 109.0];
    const B: [f64; 4] = [200.0, 10.0, 299.0, 109.0];

    #[test]
    fn scores_out_of_range_are_refused() {
        for (min, rel) in [(-0.1, 0.5), (1.5, 0.5), (0.01, 2.0), (f32::NAN, 0.5)] {
            let o = VmrdOptions {
                min_score: min,
                relation_min_score: rel,
                ..VmrdOptions::default()
            };
            let e = o.validate().unwrap_err().to_string();
            assert!(e.contains("must be a score in [0, 1]"), "{e}");
        }
        VmrdOptions::default().validate().unwrap();
    }

    #[test]
    fn perfect_predictions_score_one() {
        let mut oa = object(1, 0, A);
        let mut ob = object(2, 1, B);
        oa.children = vec![2];
        ob.parents = vec![1];
        let ds = dataset(vec![sample("00001", vec![oa, ob])]);
        let preds = vec![record(
            "00001",
            vec![
                det("a", 0.9, A, Some(centre_grasp(A))),
                det("B ", 0.8, B, Some(centre_grasp(B))),
            ],
            &[(0, 1)],
        )];
        let r = evaluate_vmrd(&ds, &preds, &VmrdOptions::default(), None).unwrap();
        // class "c": never detected -> AP 0 (reference); with the skip option it is left out
        assert_eq!(r.per_class[2].ap_g, Some(0.0));
        assert!((r.map_g.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert!((r.map_od.unwrap() - 1.0).abs() < 1e-12, "{:?}", r.map_od);
        assert_eq!((r.or, r.op, r.ia), (1.0, 1.0, 1.0));
        let skip = VmrdOptions {
            skip_classes_without_ground_truth: true,
            ..VmrdOptions::default()
        };
        let r = evaluate_vmrd(&ds, &preds, &skip, None).unwrap();
        assert_eq!(r.per_class[2].ap_g, None);
        assert!((r.map_g.unwrap() - 1.0).abs() < 1e-12);
        let json = serde_json::to_value(&r).unwrap();
        for key in [
            "map_g",
            "map_od",
            "or",
            "op",
            "ia",
            "per_class",
            "relations",
        ] {
            assert!(json.get(key).is_some(), "{key}");
        }
    }

    #[test]
    fn score_filter_and_cap() {
        let objects: Vec<Detection> = [0.5f32, 0.005, 0.9, 0.7, 0.7, 0.01]
            .iter()
            .enumerate()
            .map(|(i, &score)| Detection {
                class: 0,
                score,
                bbox: BBox::new(0.0, 0.0, 1.0, 1.0),
                grasp: None,
                index: i,
            })
            .collect();
        let opts = VmrdOptions::default();
        let kept: Vec<usize> = filter_detections(&objects, &opts)
            .iter()
            .map(|d| d.index)
            .collect();
        assert_eq!(kept, vec![2, 3, 4, 0]);
        // cap 2: the 2nd best score is 0.7, and both 0.7 are kept (Faster R-CNN rule)
        let capped = VmrdOptions {
            max_per_image: 2,
            ..opts
        };
        let kept: Vec<usize> = filter_detections(&objects, &capped)
            .iter()
            .map(|d| d.index)
            .collect();
        assert_eq!(kept, vec![2, 3, 4]);
        let one = VmrdOptions {
            max_per_image: 1,
            ..opts
        };
        assert_eq!(filter_detections(&objects, &one).len(), 1);
    }

    #[test]
    fn errors_name_the_problem() {
        let ds = dataset(vec![sample("00001", vec![object(1, 0, A)])]);
        let preds = vec![record("00001", vec![det("spoon", 0.9, A, None)], &[])];
        let err = evaluate_vmrd(&ds, &preds, &VmrdOptions::default(), None).unwrap_err();
        assert!(err.to_string().contains("\"spoon\""), "{err}");
        assert!(err.to_string().contains("objects[0]"), "{err}");
        let bad = VmrdOptions {
            box_iou_threshold: f64::NAN,
            ..VmrdOptions::default()
        };
        assert!(evaluate_vmrd(&ds, &[], &bad, None).is_err());
        // no record at all: everything missed, nothing crashes
        let r = evaluate_vmrd(&ds, &[], &VmrdOptions::default(), None).unwrap();
        assert_eq!(r.map_g, Some(0.0));
        assert_eq!(r.missing_predictions, 1);
        assert_eq!(r.ia, 1.0, "one object: no pair to get wrong");
    }
}
