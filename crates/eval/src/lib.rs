//! The field's metrics: scores a predictions file (SPEC section 6, read by
//! `mtgrasp_scene::read_predictions`) against a data set loaded by `mtgrasp_data`.
//!
//! It leaves reading files to `data` / `scene` and printing to the CLI; everything here
//! works on in-memory [`mtgrasp_data::Dataset`]s and [`mtgrasp_scene::PredictionRecord`]s
//! and returns serialisable reports.
//!
//! - **Cornell rectangle metric** ([`evaluate_cornell`]): an image is correct when its
//!   best predicted grasp has, against *any* positive ground-truth rectangle, an angle
//!   difference modulo 180 degrees under 30 and a Jaccard index over 0.25
//!   ([`RectMetric`]); accuracy = correct images / scored images.
//! - **VOC AP** ([`voc_ap`]): VOC07 11-point and all-point, exactly `voc_eval.py`'s
//!   `voc_ap`.
//! - **VMRD** ([`evaluate_vmrd`]): mAPg (detection with grasp), plain OD mAP, and the
//!   relation metrics OR / OP / IA with the per-object-count breakdown.
//!
//! # Decisions and reference behaviour
//!
//! The reference implementations are Zhang et al.'s VMRD code
//! (`ZhangHanbo/Visual-Manipulation-Relationship-Network-Pytorch`, `datasets/vmrd.py`:
//! `evaluate_multigrasp_MRFPPI`, `do_rel_single_image_eval`; `datasets/voc_eval.py`) and,
//! for the raster option, GG-CNN (`dougsm/ggcnn`, `utils/dataset_processing/grasp.py`,
//! `evaluation.py`).
//!
//! Rectangle metric:
//! - both rectangles are rebuilt from their corners ([`mtgrasp_geometry::GraspRect::from_corners`]:
//!   centre `(p0 + p2) / 2`, width `|p1 - p0|`, height `|p2 - p1|`, angle of `p0 -> p1`),
//!   like the reference's `points2label`; both thresholds are strict (`iou > 0.25`,
//!   `angle < 30`), IoU exact by default.
//! - Cornell: an image without a record, with a record listing no grasp, or without any
//!   positive rectangle counts as **wrong** (it stays in the denominator); negative
//!   rectangles are never used. Records for images that the data set lacks are ignored
//!   and listed in the report; records for images outside the selected fold are ignored.
//! - [`CornellOptions::top_k`] (default 1) scores the first `k` grasps: GG-CNN's and
//!   GR-ConvNet's `calculate_iou_match` counts an image as a success if any of its
//!   `no_grasps` detected grasps matches, with `no_grasps` = `--n-grasps`, default 1; every
//!   published Cornell number uses 1.
//! - [`IouKind::Raster`] (`eval cornell --raster-iou`) is GR-ConvNet's and GG-CNN's rule
//!   (`skumra/robotic-grasping`, `utils/dataset_processing/grasp.py`: the Cornell loader
//!   `load_from_cornell_file`, `GraspRectangle.iou`, and `calculate_iou_match` in
//!   `evaluation.py`), not an approximation of it ([`RectMetric::compare_corners`]):
//!   ground-truth corners are rounded to whole pixels (Python's `round`, halves to even);
//!   both quadrilaterals are filled as given, not as rebuilt rectangles, with
//!   `skimage.draw.polygon`'s pixel rule of scikit-image 0.18 and later (a pixel counts
//!   when it is inside, on an edge or at a vertex; nothing at negative rows or columns;
//!   [`mtgrasp_geometry::raster_polygon_iou`]); IoU = pixels filled twice / pixels filled
//!   at least once, and must exceed 0.25; the angles are those of `p0 -> p1` of the same
//!   corners, and the angle test passes *at* 30 degrees (the peer rejects only
//!   `> pi / 6`). Counting is by scan line on a 65,536-pixel canvas, so huge corners cost
//!   milliseconds; a canvas that large agrees with the peer's, which is clipped only at 0.
//!   Known agreement: on 1,944 perturbed predictions over the 81 real Cornell images of
//!   the sample (`tests/raster_reference.rs`, fixture produced by that code with
//!   scikit-image 0.26), every verdict and every pixel count is the same. What remains
//!   the caller's business: the peers crop and resize images (and so ground truth) before
//!   scoring, and scikit-image before 0.18 used a different edge rule (half-open, as
//!   GG-CNN's 2018 numbers were computed). The raster is an option only, never the default
//!   (SPEC section 4).
//!
//! mAPg (see [`VmrdOptions`] for every switch; defaults = reference):
//! - detections: the record's `objects` with score `> 0.01`, at most 100 an image over
//!   all classes (Faster R-CNN's `max_per_image` rule: keep scores `>=` the 100th best,
//!   so ties at the cut are all kept), each with its single paired grasp; an object
//!   without a grasp can never be a true positive.
//! - per class and image, ground-truth objects in annotation order each take the best-
//!   scored unused detection whose box IoU (VOC "+1", `> 0.5`) and grasp both match
//!   (quirk (a): a good box with a bad grasp is skipped, not consumed; option
//!   `consume_on_box_match`); ground truth is counted only in images with a detection of
//!   the class (quirk (b); option `count_all_ground_truth`); difficult objects are
//!   ordinary objects here (the reference loads them without filtering).
//! - AP all-point; mAPg = mean over *every* class of the data set: a class never detected
//!   gives AP 0, a class whose detections met no counted ground truth is undefined (the
//!   reference's NaN) and left out. `skip_classes_without_ground_truth` leaves out classes
//!   absent from the scored images (for data sets using few classes).
//! - ground-truth grasps of an object: its positive grasps; an object without any can
//!   only be matched with `box_only_for_objects_without_grasps` (the paper reports mAPg
//!   both ways).
//! - the reference sorts each image's detections but writes the true-positive flags back
//!   into the *unsorted* rows; its inputs arrive sorted, where that is harmless. We keep
//!   the flags with their detections, so unsorted files are scored correctly.
//!
//! OD mAP: `voc_eval.py` exactly (best-overlap object, difficult ones neither TP nor FP
//! and not in `npos`), on the same filtered detections as mAPg, VOC07 11-point by default.
//! A class without non-difficult ground truth in the scored images is undefined and left
//! out of the mean (voc_eval would give 0 with 11 points, NaN all-point). The reference's
//! results files round boxes to 0.1 px and scores to 3 decimals; we use the values as
//! given.
//!
//! Relations: detections with score `> 0.5` in file order; each takes the unused
//! same-class ground-truth object with the highest VOC IoU above 0.5; each unordered
//! detection pair (`i < j`) is a true positive when both matched and the predicted
//! relation (from the record's `relations`: parent / child / none) equals the ground
//! truth's, read from the first object's `children` / `parents` lists as the reference
//! does; every other pair is a false positive. OR = TP / ground-truth pairs
//! (`n (n - 1) / 2` an image, 0 if none), OP = TP / (TP + FP) (0 if none), IA = images
//! with no false positive and all pairs right / scored images. A pair related both ways
//! takes the higher-scored relation.
//!
//! Ties: the reference sorts with numpy's unstable quicksort, so its order among equal
//! scores (and equal overlaps) is unspecified; we break every tie deterministically (the
//! earlier image, then the earlier detection in file order, then the first object).

mod cornell;
mod error;
mod grasp_ap;
mod od;
mod rect_metric;
mod relations;
mod select;
mod vmrd;
mod voc;

pub use cornell::{CornellImageResult, CornellOptions, CornellReport, evaluate_cornell};
pub use error::EvalError;
pub use rect_metric::{IouKind, RectComparison, RectMetric};
pub use relations::{RelationReport, RelationsByCount};
pub use vmrd::{ClassResult, VmrdOptions, VmrdReport, evaluate_vmrd};
pub use voc::{ApMethod, precision_recall, voc_ap};
