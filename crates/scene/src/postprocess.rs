//! The paper's post-processing (section III.D): from raw decoded detections to a [`Scene`].
//!
//! Steps, each threshold a field of [`PostprocessConfig`]:
//! 1. **Score filter**: objects and grasps scoring at or below their threshold are dropped
//!    (the reference keeps detections with score `> 0.01`).
//! 2. **NMS**: greedy per-class NMS for object boxes (continuous IoU, suppress above 0.3 as
//!    the reference) and rotated NMS for grasp rectangles (exact polygon IoU), per grasp
//!    class by default so that a grasp on a pen is not suppressed by one on the notebook
//!    under it. Objects are then capped to the best `max_objects` (100). The grasp NMS is
//!    [`mtgrasp_geometry::nms_rects`], which first tries cheap upper bounds on the IoU
//!    (enclosing boxes, areas, crossing strips), so that only pairs that may pass the
//!    threshold pay for exact polygon clipping.
//! 3. **Grouping and pairing**: each object takes the best-scoring grasp *of its own
//!    class* whose overlap with the object box is above `pairing_threshold`. The paper
//!    measures that overlap as the IoU of the two boxes ([`PairingOverlap::Iou`], the
//!    default); because a grasp rectangle is usually much smaller than its object's box,
//!    [`PairingOverlap::IntersectionOverGrasp`] (the share of the grasp inside the box) is
//!    offered too. Grasps are not consumed: two overlapping objects of one class may pair
//!    with the same grasp, as in the paper. An object with no candidate keeps
//!    `grasp: None`.
//! 4. **Relations** from the children classes (CC, as the paper; FC too with `use_fc`):
//!    for object A and each class `c` whose CC score is above `relation_score_threshold`,
//!    the child is the *other* detected object of class `c` whose box overlaps A's best,
//!    provided that overlap is above `child_overlap_threshold`; ties in overlap go to the
//!    higher score, then the lower index. That gives the candidate edge "child lies on A"
//!    scored by the CC value. With `use_fc`, FC adds "B lies on the best-overlapping
//!    object of each father class of B" the same way; a pair proposed by both keeps the
//!    higher score. Cycles are then broken by [`RelationGraph::new`].
//!
//! The CC / FC "none" entry (the last one) is not a class and never creates an edge.
//! GD-only mode (Cornell): no objects and grasps without classes; it only filters, runs
//! NMS and sorts grasps.

use crate::graph::{Relation, RelationGraph};
use crate::scene::{Scene, SceneGrasp, SceneObject};
use crate::{GraspDet, ObjectDet, SceneError};
use mtgrasp_geometry::{
    BBox, GraspRect, nms_boxes, nms_rects, rect_bbox_intersection, rect_bbox_iou,
};
use serde::{Deserialize, Serialize};

/// How the overlap between an object box and a grasp rectangle is measured for pairing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairingOverlap {
    /// Intersection over union of the box and the (oriented) grasp rectangle, as the
    /// paper writes it. Small: a grasp fully inside a large box has a low IoU.
    #[default]
    Iou,
    /// Area of the grasp rectangle inside the box over the rectangle's area, in `[0, 1]`.
    IntersectionOverGrasp,
}

impl PairingOverlap {
    /// The overlap of an oriented grasp rectangle with a box, in `[0, 1]`.
    pub fn measure(self, grasp: &GraspRect, bbox: &BBox) -> f64 {
        match self {
            Self::Iou => rect_bbox_iou(grasp, bbox),
            Self::IntersectionOverGrasp => {
                let area = grasp.area();
                if area > 0.0 {
                    (rect_bbox_intersection(grasp, bbox) / area).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            }
        }
    }

    /// A sensible threshold for this measure: 0.01 for IoU (the grasp must really touch
    /// the box; grasps at the edge of a large flat object have a tiny IoU), 0.5 for
    /// intersection over grasp (at least half the grasp on the box).
    pub fn default_threshold(self) -> f64 {
        match self {
            Self::Iou => 0.01,
            Self::IntersectionOverGrasp => 0.5,
        }
    }
}

/// How the overlap between two object boxes is measured when matching a CC / FC class to
/// a detected object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RelationOverlap {
    /// Box IoU (continuous convention), as the paper ("matching boxes with IOU").
    #[default]
    Iou,
    /// Intersection over the smaller box's area: 1 for a small object lying fully on a
    /// large one.
    IntersectionOverSmaller,
}

impl RelationOverlap {
    /// The overlap of two boxes, in `[0, 1]`.
    pub fn measure(self, a: &BBox, b: &BBox) -> f64 {
        match self {
            Self::Iou => a.iou(b),
            Self::IntersectionOverSmaller => {
                let smaller = a.area().min(b.area());
                if smaller > 0.0 {
                    (a.intersection(b) / smaller).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            }
        }
    }
}

/// Every threshold of the post-processing, with the paper's / reference defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PostprocessConfig {
    /// Objects with score (objectness x class probability) at or below are dropped.
    /// Default 0.01 (reference).
    pub object_score_threshold: f32,
    /// Per-class object NMS: a box overlapping a better one of its class with IoU above
    /// this is suppressed. Default 0.3 (reference).
    pub object_nms_iou: f64,
    /// At most this many objects per image, best first. Default 100 (reference).
    pub max_objects: usize,
    /// Grasps with score at or below are dropped. Default 0.01.
    pub grasp_score_threshold: f32,
    /// Rotated grasp NMS: a rectangle overlapping a better one with polygon IoU above this
    /// is suppressed. Default 0.3.
    pub grasp_nms_iou: f64,
    /// Run grasp NMS within each grasp class (default) rather than over all grasps.
    pub grasp_nms_per_class: bool,
    /// At most this many grasps in [`Scene::grasps`], best first (pairing sees all kept
    /// grasps). Default 100.
    pub max_grasps: usize,
    /// How object-grasp overlap is measured. Default [`PairingOverlap::Iou`] (the paper).
    pub pairing_overlap: PairingOverlap,
    /// A grasp pairs with an object only if their overlap is above this. Default 0.01
    /// ([`PairingOverlap::default_threshold`] of IoU; use 0.5 with intersection over grasp).
    pub pairing_threshold: f64,
    /// A CC (or FC) class counts when its sigmoid score is above this. Default 0.5.
    pub relation_score_threshold: f32,
    /// How the boxes of an object and its candidate child are compared.
    /// Default [`RelationOverlap::Iou`] (the paper).
    pub child_overlap: RelationOverlap,
    /// The matched child must overlap the parent by more than this. Default 0 (any
    /// overlap: an object lying on another overlaps it in a top-down view).
    pub child_overlap_threshold: f64,
    /// Also derive relations from the father classes (FC). Default false: the paper uses
    /// CC only, as it was the more accurate of the two.
    pub use_fc: bool,
}

impl Default for PostprocessConfig {
    fn default() -> Self {
        Self {
            object_score_threshold: 0.01,
            object_nms_iou: 0.3,
            max_objects: 100,
            grasp_score_threshold: 0.01,
            grasp_nms_iou: 0.3,
            grasp_nms_per_class: true,
            max_grasps: 100,
            pairing_overlap: PairingOverlap::Iou,
            pairing_threshold: PairingOverlap::Iou.default_threshold(),
            relation_score_threshold: 0.5,
            child_overlap: RelationOverlap::Iou,
            child_overlap_threshold: 0.0,
            use_fc: false,
        }
    }
}

impl PostprocessConfig {
    /// Checks that every threshold is a finite number in its range.
    pub fn validate(&self) -> Result<(), SceneError> {
        let unit = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(SceneError::InvalidConfig(format!(
                    "{name} must be in [0, 1], got {v}"
                )))
            }
        };
        unit("object_score_threshold", self.object_score_threshold.into())?;
        unit("object_nms_iou", self.object_nms_iou)?;
        unit("grasp_score_threshold", self.grasp_score_threshold.into())?;
        unit("grasp_nms_iou", self.grasp_nms_iou)?;
        unit("pairing_threshold", self.pairing_threshold)?;
        unit(
            "relation_score_threshold",
            self.relation_score_threshold.into(),
        )?;
        unit("child_overlap_threshold", self.child_overlap_threshold)?;
        Ok(())
    }
}

fn check_detections(
    objects: &[ObjectDet],
    grasps: &[GraspDet],
    n_classes: usize,
) -> Result<(), SceneError> {
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    for (index, o) in objects.iter().enumerate() {
        let bad = |message: String| SceneError::InvalidDetection {
            kind: "object",
            index,
            message,
        };
        if n_classes == 0 {
            return Err(bad("object detections need class names (none given)".into()));
        }
        if o.class_probs.len() != n_classes {
            return Err(bad(format!(
                "{} class probabilities for {n_classes} classes",
                o.class_probs.len()
            )));
        }
        for (name, v) in [("fc", &o.fc), ("cc", &o.cc)] {
            if !v.is_empty() && v.len() != n_classes + 1 {
                return Err(bad(format!(
                    "{} {name} scores, expected {} ({n_classes} classes + none) or none",
                    v.len(),
                    n_classes + 1
                )));
            }
        }
        if !(o.objectness.is_finite() && finite(&o.class_probs) && finite(&o.fc) && finite(&o.cc)) {
            return Err(bad("non-finite score".into()));
        }
        o.bbox.validate().map_err(|e| bad(e.to_string()))?;
    }
    for (index, g) in grasps.iter().enumerate() {
        let bad = |message: String| SceneError::InvalidDetection {
            kind: "grasp",
            index,
            message,
        };
        if !g.class_probs.is_empty() && g.class_probs.len() != n_classes {
            return Err(bad(format!(
                "{} class probabilities for {n_classes} classes",
                g.class_probs.len()
            )));
        }
        if !(g.graspability.is_finite() && finite(&g.class_probs)) {
            return Err(bad("non-finite score".into()));
        }
        g.rect.validate().map_err(|e| bad(e.to_string()))?;
    }
    Ok(())
}

/// Indices of `scores` sorted best first, ties by index.
fn best_first(idx: &mut [usize], score: impl Fn(usize) -> f32) {
    idx.sort_by(|&a, &b| score(b).total_cmp(&score(a)).then(a.cmp(&b)));
}

/// Class names whose score is above `threshold` (the trailing "none" excluded), strongest
/// first.
fn classes_above(scores: &[f32], class_names: &[String], threshold: f32) -> Vec<usize> {
    let n = scores.len().min(class_names.len());
    let mut idx: Vec<usize> = (0..n).filter(|&c| scores[c] > threshold).collect();
    best_first(&mut idx, |c| scores[c]);
    idx
}

/// Runs the post-processing on one image's raw detections.
///
/// `class_names[c]` names class `c` of the detections' class distributions; it may be
/// empty in GD-only mode (no objects, grasps without classes). Errors on a bad config, on
/// detections whose score vectors do not match `class_names`, and on non-finite or
/// degenerate boxes and rectangles (each error names the detection).
pub fn postprocess(
    objects: &[ObjectDet],
    grasps: &[GraspDet],
    class_names: &[String],
    config: &PostprocessConfig,
) -> Result<Scene, SceneError> {
    config.validate()?;
    check_detections(objects, grasps, class_names.len())?;
    let input = Input {
        objects,
        grasps,
        class_names,
        config,
    };
    let kept_objects = object_nms(&input);
    let kept_grasps = grasp_nms(&input);
    let paired = pair(&input, &kept_objects, &kept_grasps);
    let children_of = related_classes(&input, &kept_objects, |o| &o.cc);
    let parents_of = related_classes(&input, &kept_objects, |o| &o.fc);
    let candidates = candidate_relations(&input, &kept_objects, &children_of, &parents_of);
    let graph = RelationGraph::new(kept_objects.kept.len(), candidates)?;
    Ok(build_scene(
        &input,
        &kept_objects,
        &kept_grasps,
        &paired,
        &children_of,
        &parents_of,
        &graph,
    ))
}

/// The arguments of one [`postprocess`] call, as every step reads them.
struct Input<'a> {
    objects: &'a [ObjectDet],
    grasps: &'a [GraspDet],
    class_names: &'a [String],
    config: &'a PostprocessConfig,
}

/// The detections of one kind that pass the score filter and NMS (steps 1-2), with the
/// score and class of every input detection.
struct Kept<C> {
    /// Score of each input detection, indexed like the input.
    score: Vec<f32>,
    /// Class of each input detection, indexed like the input.
    class: Vec<C>,
    /// Indices into the input of the kept detections, best first.
    kept: Vec<usize>,
}

/// Steps 1-2 for objects: score filter, per-class NMS, best first, cap at `max_objects`.
fn object_nms(input: &Input) -> Kept<usize> {
    let (objects, config) = (input.objects, input.config);
    let obj_score: Vec<f32> = objects.iter().map(ObjectDet::score).collect();
    let obj_class: Vec<usize> = objects.iter().map(ObjectDet::class).collect();
    let mut by_class: Vec<Vec<usize>> = vec![Vec::new(); input.class_names.len()];
    for (i, &s) in obj_score.iter().enumerate() {
        if s > config.object_score_threshold {
            by_class[obj_class[i]].push(i);
        }
    }
    let mut kept_objects: Vec<usize> = Vec::new();
    for members in &by_class {
        if members.is_empty() {
            continue;
        }
        let boxes: Vec<BBox> = members.iter().map(|&i| objects[i].bbox).collect();
        let scores: Vec<f32> = members.iter().map(|&i| obj_score[i]).collect();
        kept_objects.extend(
            nms_boxes(&boxes, &scores, config.object_nms_iou)
                .into_iter()
                .map(|k| members[k]),
        );
    }
    best_first(&mut kept_objects, |i| obj_score[i]);
    kept_objects.truncate(config.max_objects);
    Kept {
        score: obj_score,
        class: obj_class,
        kept: kept_objects,
    }
}

/// Steps 1-2 for grasps: score filter, rotated NMS (per class by default), best first.
fn grasp_nms(input: &Input) -> Kept<Option<usize>> {
    let (grasps, config) = (input.grasps, input.config);
    let grasp_class: Vec<Option<usize>> = grasps.iter().map(GraspDet::class).collect();
    // `GraspDet::score` without a second argmax.
    let grasp_score: Vec<f32> = grasps
        .iter()
        .zip(&grasp_class)
        .map(|(g, c)| match c {
            Some(c) => g.graspability * g.class_probs[*c],
            None => g.graspability,
        })
        .collect();
    // Group key: class + 1, 0 for class-less grasps; everything in group 0 when NMS is
    // class-agnostic.
    let key = |i: usize| match (config.grasp_nms_per_class, grasp_class[i]) {
        (true, Some(c)) => c + 1,
        _ => 0,
    };
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); input.class_names.len() + 1];
    for (i, &s) in grasp_score.iter().enumerate() {
        if s > config.grasp_score_threshold {
            groups[key(i)].push(i);
        }
    }
    let mut kept_grasps: Vec<usize> = Vec::new();
    for members in &groups {
        if members.is_empty() {
            continue;
        }
        let scores: Vec<f32> = members.iter().map(|&i| grasp_score[i]).collect();
        let kept = nms_rects(
            &members.iter().map(|&i| &grasps[i].rect).collect::<Vec<_>>(),
            &scores,
            config.grasp_nms_iou,
        );
        kept_grasps.extend(kept.into_iter().map(|k| members[k]));
    }
    best_first(&mut kept_grasps, |i| grasp_score[i]);
    Kept {
        score: grasp_score,
        class: grasp_class,
        kept: kept_grasps,
    }
}

/// Step 3, grouping: the kept grasps of each class, best first (class-less ones left out).
fn grasps_by_class(kept_grasps: &Kept<Option<usize>>, n_classes: usize) -> Vec<Vec<usize>> {
    let mut grasps_of_class: Vec<Vec<usize>> = vec![Vec::new(); n_classes];
    for &g in &kept_grasps.kept {
        if let Some(c) = kept_grasps.class[g] {
            grasps_of_class[c].push(g); // stays best first
        }
    }
    grasps_of_class
}

/// Step 3, pairing: for each kept object, the best same-class grasp overlapping its box
/// enough.
fn pair(
    input: &Input,
    kept_objects: &Kept<usize>,
    kept_grasps: &Kept<Option<usize>>,
) -> Vec<Option<usize>> {
    let config = input.config;
    let grasps_of_class = grasps_by_class(kept_grasps, input.class_names.len());
    kept_objects
        .kept
        .iter()
        .map(|&o| {
            let bbox = &input.objects[o].bbox;
            // Best first, so the first one passing the threshold is the best-scoring.
            grasps_of_class[kept_objects.class[o]]
                .iter()
                .copied()
                .find(|&g| {
                    config.pairing_overlap.measure(&input.grasps[g].rect, bbox)
                        > config.pairing_threshold
                })
        })
        .collect()
}

/// Step 4: for each scene object (`kept_objects.kept[k]` is scene object k), the classes
/// whose score in `scores` (its CC or FC vector) is above the relation threshold.
fn related_classes(
    input: &Input,
    kept_objects: &Kept<usize>,
    scores: impl Fn(&ObjectDet) -> &[f32],
) -> Vec<Vec<usize>> {
    kept_objects
        .kept
        .iter()
        .map(|&o| {
            classes_above(
                scores(&input.objects[o]),
                input.class_names,
                input.config.relation_score_threshold,
            )
        })
        .collect()
}

/// Step 4: the other scene object of class `c` overlapping scene object `k` best.
fn best_match(input: &Input, kept_objects: &Kept<usize>, k: usize, c: usize) -> Option<usize> {
    let (objects, config) = (input.objects, input.config);
    let bbox = &objects[kept_objects.kept[k]].bbox;
    let mut best: Option<(usize, f64)> = None;
    for (j, &o) in kept_objects.kept.iter().enumerate() {
        if j == k || kept_objects.class[o] != c {
            continue;
        }
        let overlap = config.child_overlap.measure(bbox, &objects[o].bbox);
        if overlap <= config.child_overlap_threshold {
            continue;
        }
        // Scene objects are best first, so on equal overlap the earlier one (higher
        // score, then lower index) stays.
        if best.is_none_or(|(_, b)| overlap > b) {
            best = Some((j, overlap));
        }
    }
    best.map(|(j, _)| j)
}

/// Step 4: the candidate edges between scene objects, from CC and (with `use_fc`) FC,
/// before cycles are broken.
fn candidate_relations(
    input: &Input,
    kept_objects: &Kept<usize>,
    children_of: &[Vec<usize>],
    parents_of: &[Vec<usize>],
) -> Vec<Relation> {
    let objects = input.objects;
    let mut candidates: Vec<Relation> = Vec::new();
    for (k, classes) in children_of.iter().enumerate() {
        let cc = &objects[kept_objects.kept[k]].cc;
        for &c in classes {
            if let Some(child) = best_match(input, kept_objects, k, c) {
                candidates.push(Relation {
                    parent: k,
                    child,
                    score: cc[c],
                });
            }
        }
    }
    if input.config.use_fc {
        for (k, classes) in parents_of.iter().enumerate() {
            let fc = &objects[kept_objects.kept[k]].fc;
            for &c in classes {
                if let Some(parent) = best_match(input, kept_objects, k, c) {
                    candidates.push(Relation {
                        parent,
                        child: k,
                        score: fc[c],
                    });
                }
            }
        }
    }
    candidates
}

/// The scene: the kept objects with their paired grasp and relation classes, the best
/// `max_grasps` kept grasps, and the relation graph's edges.
fn build_scene(
    input: &Input,
    kept_objects: &Kept<usize>,
    kept_grasps: &Kept<Option<usize>>,
    paired: &[Option<usize>],
    children_of: &[Vec<usize>],
    parents_of: &[Vec<usize>],
    graph: &RelationGraph,
) -> Scene {
    let (objects, grasps, class_names) = (input.objects, input.grasps, input.class_names);
    let class_name = |c: Option<usize>| c.and_then(|c| class_names.get(c).cloned());
    let scene_grasp = |g: usize| {
        SceneGrasp::from_rect(
            &grasps[g].rect,
            kept_grasps.score[g],
            class_name(kept_grasps.class[g]),
        )
    };
    let names = |v: &[usize]| v.iter().map(|&c| class_names[c].clone()).collect();
    Scene {
        objects: kept_objects
            .kept
            .iter()
            .enumerate()
            .map(|(k, &o)| SceneObject {
                bbox: objects[o].bbox,
                class: class_names[kept_objects.class[o]].clone(),
                score: kept_objects.score[o],
                grasp: paired[k].map(scene_grasp),
                children: names(&children_of[k]),
                parents: names(&parents_of[k]),
            })
            .collect(),
        grasps: kept_grasps
            .kept
            .iter()
            .take(input.config.max_grasps)
            .map(|&g| scene_grasp(g))
            .collect(),
        relations: graph.relations().to_vec(),
        dropped_relations: graph.dropped().to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_geometry::GraspRect;

    fn names() -> Vec<String> {
        ["box", "apple", "cup"].map(String::from).to_vec()
    }

    /// An object of class `class` (of 3) with score `score`, children classes `cc`.
    fn obj(b: [f64; 4], class: usize, score: f32, cc: &[usize]) -> ObjectDet {
        let mut class_probs = vec![0.0; 3];
        class_probs[class] = 1.0;
        let mut ccv = vec![0.0; 4];
        for &c in cc {
            ccv[c] = 0.9;
        }
        ObjectDet {
            bbox: BBox::new(b[0], b[1], b[2], b[3]),
            objectness: score,
            class_probs,
            fc: vec![0.0; 4],
            cc: ccv,
        }
    }

    fn grasp(rect: GraspRect, class: Option<usize>, score: f32) -> GraspDet {
        let class_probs = match class {
            Some(c) => {
                let mut v = vec![0.0; 3];
                v[c] = 1.0;
                v
            }
            None => vec![],
        };
        GraspDet {
            rect,
            graspability: score,
            class_probs,
        }
    }

    #[test]
    fn object_nms_is_per_class_and_capped() {
        let objs = [
            obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[]),
            obj([5.0, 0.0, 105.0, 100.0], 0, 0.8, &[]), // suppressed by the first
            obj([5.0, 0.0, 105.0, 100.0], 1, 0.7, &[]), // other class: kept
            obj([300.0, 0.0, 400.0, 100.0], 0, 0.005, &[]), // below the score threshold
        ];
        let s = postprocess(&objs, &[], &names(), &PostprocessConfig::default()).unwrap();
        assert_eq!(s.objects.len(), 2);
        assert_eq!(
            (s.objects[0].class.as_str(), s.objects[1].class.as_str()),
            ("box", "apple")
        );
        let cfg = PostprocessConfig {
            max_objects: 1,
            ..Default::default()
        };
        assert_eq!(
            postprocess(&objs, &[], &names(), &cfg)
                .unwrap()
                .objects
                .len(),
            1
        );
        let cfg = PostprocessConfig {
            object_nms_iou: 1.0,
            ..Default::default()
        };
        assert_eq!(
            postprocess(&objs, &[], &names(), &cfg)
                .unwrap()
                .objects
                .len(),
            3
        );
    }

    #[test]
    fn grasp_nms_rotated_and_per_class() {
        let a = GraspRect::new(50.0, 50.0, 40.0, 10.0, 0.0);
        let near = GraspRect::new(52.0, 50.0, 40.0, 10.0, 0.05);
        let crossed = GraspRect::new(50.0, 50.0, 40.0, 10.0, std::f64::consts::FRAC_PI_2);
        let gs = [
            grasp(a, Some(0), 0.9),
            grasp(near, Some(0), 0.8), // same class, overlapping: suppressed
            grasp(near, Some(1), 0.7), // another class: kept per class
            grasp(crossed, Some(0), 0.6), // perpendicular: low IoU, kept
        ];
        let cfg = PostprocessConfig::default();
        let s = postprocess(&[], &gs, &names(), &cfg).unwrap();
        let scores: Vec<f32> = s.grasps.iter().map(|g| g.score).collect();
        assert_eq!(scores, vec![0.9, 0.7, 0.6]);
        let cfg = PostprocessConfig {
            grasp_nms_per_class: false,
            ..Default::default()
        };
        let s = postprocess(&[], &gs, &names(), &cfg).unwrap();
        assert_eq!(s.grasps.len(), 2);
    }

    #[test]
    fn gd_only_mode_sorts_classless_grasps() {
        let gs = [
            grasp(GraspRect::new(10.0, 10.0, 20.0, 5.0, 0.0), None, 0.3),
            grasp(GraspRect::new(80.0, 80.0, 20.0, 5.0, 1.0), None, 0.95),
            grasp(GraspRect::new(150.0, 80.0, 20.0, 5.0, 1.0), None, 0.001),
        ];
        let s = postprocess(&[], &gs, &[], &PostprocessConfig::default()).unwrap();
        assert!(s.objects.is_empty());
        assert_eq!(s.grasps.len(), 2);
        assert_eq!(s.grasps[0].score, 0.95);
        assert!(s.grasps[0].class.is_none());
        let rec = s.to_record("pcd0100");
        assert!(rec.validate().is_ok() && rec.objects.is_empty());
    }

    #[test]
    fn pairing_iou_versus_intersection_over_grasp() {
        // A large box; grasp A lies fully inside (small IoU, IoG 1), grasp B is bigger and
        // only half on the box but has a larger IoU and a higher score.
        let bx = obj([0.0, 0.0, 200.0, 200.0], 0, 0.9, &[]);
        let inside = GraspRect::new(100.0, 100.0, 40.0, 20.0, 0.0); // 800 px^2 in 40000
        let half_out = GraspRect::new(200.0, 100.0, 200.0, 100.0, 0.0); // 10000 of 20000 in
        let gs = [grasp(inside, Some(0), 0.6), grasp(half_out, Some(0), 0.8)];
        let iou_cfg = PostprocessConfig {
            pairing_threshold: 0.1,
            ..Default::default()
        };
        let s = postprocess(std::slice::from_ref(&bx), &gs, &names(), &iou_cfg).unwrap();
        // IoU: inside = 0.02 (fails 0.1), half_out = 10000 / 50000 = 0.2 (passes).
        let paired = s.objects[0].grasp.as_ref().unwrap();
        assert_eq!(paired.score, 0.8);
        let iog_cfg = PostprocessConfig {
            pairing_overlap: PairingOverlap::IntersectionOverGrasp,
            pairing_threshold: 0.6,
            ..Default::default()
        };
        let s = postprocess(std::slice::from_ref(&bx), &gs, &names(), &iog_cfg).unwrap();
        // IoG: inside = 1.0 (passes), half_out = 0.5 (fails 0.6).
        assert_eq!(s.objects[0].grasp.as_ref().unwrap().score, 0.6);
        assert_eq!(
            s.objects[0].grasp.as_ref().unwrap().class.as_deref(),
            Some("box")
        );
    }

    #[test]
    fn pairing_needs_same_class_and_overlap() {
        let objs = [
            obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[]),
            obj([300.0, 0.0, 400.0, 100.0], 2, 0.8, &[]),
        ];
        let g = GraspRect::new(50.0, 50.0, 40.0, 20.0, 0.3);
        let gs = [grasp(g, Some(1), 0.99), grasp(g, Some(2), 0.5)];
        let s = postprocess(&objs, &gs, &names(), &PostprocessConfig::default()).unwrap();
        // The box has only an apple grasp and a cup grasp on it: no box grasp.
        assert!(s.objects[0].grasp.is_none());
        // The cup's grasp is far away from the cup.
        assert!(s.objects[1].grasp.is_none());
        assert_eq!(s.grasps.len(), 2);
    }

    #[test]
    fn relations_from_cc_with_same_class_resolved_by_overlap() {
        // Object 0 (box) has an apple on top; two apples are detected, only the second
        // overlaps the box.
        let objs = [
            obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[1]),
            obj([400.0, 0.0, 450.0, 50.0], 1, 0.8, &[]),
            obj([60.0, 60.0, 110.0, 110.0], 1, 0.7, &[]),
        ];
        let s = postprocess(&objs, &[], &names(), &PostprocessConfig::default()).unwrap();
        assert_eq!(s.objects[0].children, vec!["apple"]);
        assert_eq!(s.relations.len(), 1);
        assert_eq!((s.relations[0].parent, s.relations[0].child), (0, 2));
        assert!((s.relations[0].score - 0.9).abs() < 1e-6);
        // Requiring more overlap than there is removes the edge.
        let cfg = PostprocessConfig {
            child_overlap_threshold: 0.5,
            ..Default::default()
        };
        assert!(
            postprocess(&objs, &[], &names(), &cfg)
                .unwrap()
                .relations
                .is_empty()
        );
    }

    #[test]
    fn same_class_objects_only_overlap_tells_which_is_on_which() {
        // Two boxes, one on the other: each box's CC says "a box is on me" (the top one
        // weakly). The best-overlapping other box is the match, never the box itself; the
        // contradiction becomes a 2-cycle, broken by dropping the weaker claim.
        let mut top = obj([40.0, 40.0, 90.0, 90.0], 0, 0.8, &[0]);
        top.cc[0] = 0.55;
        let objs = [obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[0]), top];
        let cfg = PostprocessConfig {
            object_nms_iou: 0.5, // the boxes overlap with IoU 0.25: keep both
            ..Default::default()
        };
        let s = postprocess(&objs, &[], &names(), &cfg).unwrap();
        assert_eq!(s.relations.len(), 1);
        assert_eq!((s.relations[0].parent, s.relations[0].child), (0, 1));
        assert_eq!(s.dropped_relations.len(), 1);
        // Three apples: the box's apple is the one overlapping it most.
        let objs = [
            obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[1]),
            obj([90.0, 90.0, 140.0, 140.0], 1, 0.85, &[]), // barely overlaps
            obj([30.0, 30.0, 70.0, 70.0], 1, 0.6, &[]),    // lies inside: best overlap
            obj([300.0, 300.0, 340.0, 340.0], 1, 0.95, &[]), // elsewhere
        ];
        let s = postprocess(&objs, &[], &names(), &PostprocessConfig::default()).unwrap();
        // Scene order is by score: apple@300 (0.95), box (0.9), apple@90 (0.85), apple@30.
        let box_idx = s.objects.iter().position(|o| o.class == "box").unwrap();
        let inner = s.objects.iter().position(|o| o.bbox.xmin == 30.0).unwrap();
        assert_eq!(s.relations.len(), 1);
        assert_eq!(
            (s.relations[0].parent, s.relations[0].child),
            (box_idx, inner)
        );
    }

    #[test]
    fn fc_is_used_only_when_asked() {
        let mut top = obj([20.0, 20.0, 60.0, 60.0], 1, 0.8, &[]);
        top.fc[0] = 0.8; // "I lie on a box"
        let objs = [obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[]), top];
        let s = postprocess(&objs, &[], &names(), &PostprocessConfig::default()).unwrap();
        assert!(s.relations.is_empty());
        assert_eq!(s.objects[1].parents, vec!["box"]);
        let cfg = PostprocessConfig {
            use_fc: true,
            ..Default::default()
        };
        let s = postprocess(&objs, &[], &names(), &cfg).unwrap();
        assert_eq!((s.relations[0].parent, s.relations[0].child), (0, 1));
    }

    #[test]
    fn contradictory_cc_makes_a_cycle_that_is_broken() {
        // Box says "apple on me" (0.9), apple says "box on me" (0.6 after edit).
        let mut apple = obj([20.0, 20.0, 60.0, 60.0], 1, 0.8, &[0]);
        apple.cc[0] = 0.6;
        let objs = [obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[1]), apple];
        let s = postprocess(&objs, &[], &names(), &PostprocessConfig::default()).unwrap();
        assert_eq!(s.relations.len(), 1);
        assert_eq!((s.relations[0].parent, s.relations[0].child), (0, 1));
        assert_eq!(s.dropped_relations.len(), 1);
        assert_eq!(s.dropped_relations[0].relation.parent, 1);
        assert_eq!(s.dropped_relations[0].cycle, vec![0, 1, 0]);
    }

    #[test]
    fn none_class_never_makes_an_edge() {
        let mut o = obj([0.0, 0.0, 100.0, 100.0], 0, 0.9, &[]);
        o.cc[3] = 0.99; // "none"
        let objs = [o, obj([10.0, 10.0, 50.0, 50.0], 2, 0.8, &[])];
        let s = postprocess(&objs, &[], &names(), &PostprocessConfig::default()).unwrap();
        assert!(s.objects[0].children.is_empty() && s.relations.is_empty());
    }

    proptest::proptest! {
        /// Random frames: the scene keeps every invariant the rest of mtgrasp relies on.
        #[test]
        fn random_frames_keep_the_invariants(
            objs in proptest::collection::vec(
                (0.0f64..300.0, 0.0f64..300.0, 5.0f64..150.0, 5.0f64..150.0, 0usize..3,
                 0.0f32..1.0, proptest::collection::vec(0.0f32..1.0, 4)),
                0..12),
            gs in proptest::collection::vec(
                (0.0f64..400.0, 0.0f64..400.0, 2.0f64..80.0, 2.0f64..40.0, -4.0f64..4.0,
                 proptest::option::of(0usize..3), 0.0f32..1.0),
                0..40),
            iog in proptest::bool::ANY,
        ) {
            let objects: Vec<ObjectDet> = objs
                .iter()
                .map(|(x, y, w, h, c, s, cc)| {
                    let mut o = obj([*x, *y, x + w, y + h], *c, *s, &[]);
                    o.cc = cc.clone();
                    o
                })
                .collect();
            let grasps: Vec<GraspDet> = gs
                .iter()
                .map(|&(x, y, w, h, a, c, s)| grasp(GraspRect::new(x, y, w, h, a), c, s))
                .collect();
            let cfg = PostprocessConfig {
                pairing_overlap: if iog {
                    PairingOverlap::IntersectionOverGrasp
                } else {
                    PairingOverlap::Iou
                },
                pairing_threshold: if iog { 0.5 } else { 0.01 },
                ..Default::default()
            };
            let s = postprocess(&objects, &grasps, &names(), &cfg).unwrap();
            proptest::prop_assert!(s.grasps.windows(2).all(|w| w[0].score >= w[1].score));
            proptest::prop_assert!(s.objects.windows(2).all(|w| w[0].score >= w[1].score));
            for (i, a) in s.objects.iter().enumerate() {
                proptest::prop_assert!(a.score > cfg.object_score_threshold);
                for b in &s.objects[i + 1..] {
                    if a.class == b.class {
                        proptest::prop_assert!(a.bbox.iou(&b.bbox) <= cfg.object_nms_iou);
                    }
                }
                if let Some(g) = &a.grasp {
                    proptest::prop_assert_eq!(g.class.as_deref(), Some(a.class.as_str()));
                    let overlap = cfg.pairing_overlap.measure(&g.rect().unwrap(), &a.bbox);
                    proptest::prop_assert!(overlap > cfg.pairing_threshold);
                }
            }
            let g = s.graph().unwrap();
            proptest::prop_assert!(g.dropped().is_empty());
            for r in &s.relations {
                let (p, c) = (&s.objects[r.parent], &s.objects[r.child]);
                proptest::prop_assert!(p.children.contains(&c.class));
                proptest::prop_assert!(p.bbox.iou(&c.bbox) > 0.0);
            }
            let rec = s.to_record("x");
            proptest::prop_assert!(rec.validate().is_ok());
            // Dropped relations are not part of the file format.
            let kept = Scene {
                dropped_relations: vec![],
                ..s
            };
            proptest::prop_assert_eq!(Scene::from_record(&rec).unwrap(), kept);
        }
    }

    #[test]
    fn no_detections_at_all() {
        let s = postprocess(&[], &[], &names(), &PostprocessConfig::default()).unwrap();
        assert_eq!(s, Scene::default());
    }

    #[test]
    fn bad_shapes_and_numbers_are_errors() {
        let cfg = PostprocessConfig::default();
        let mut o = obj([0.0, 0.0, 10.0, 10.0], 0, 0.9, &[]);
        o.cc.pop();
        let e = postprocess(&[o], &[], &names(), &cfg).unwrap_err();
        assert!(e.to_string().contains("object detection 0") && e.to_string().contains("cc"));
        let mut o = obj([0.0, 0.0, 10.0, 10.0], 0, 0.9, &[]);
        o.bbox.xmax = f64::NAN;
        assert!(postprocess(&[o], &[], &names(), &cfg).is_err());
        let o = obj([0.0, 0.0, 10.0, 10.0], 0, 0.9, &[]);
        assert!(postprocess(&[o], &[], &[], &cfg).is_err());
        let g = grasp(GraspRect::new(0.0, 0.0, 0.0, 1.0, 0.0), None, 0.5);
        let e = postprocess(&[], &[g], &names(), &cfg).unwrap_err();
        assert!(e.to_string().contains("grasp detection 0"), "{e}");
        let mut g = grasp(GraspRect::new(0.0, 0.0, 5.0, 1.0, 0.0), Some(0), 0.5);
        g.class_probs.push(0.0);
        assert!(postprocess(&[], &[g], &names(), &cfg).is_err());
        let g = grasp(GraspRect::new(0.0, 0.0, 5.0, 1.0, 0.0), None, f32::NAN);
        assert!(postprocess(&[], &[g], &names(), &cfg).is_err());
        let bad = PostprocessConfig {
            object_nms_iou: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            postprocess(&[], &[], &names(), &bad),
            Err(SceneError::InvalidConfig(_))
        ));
    }
}
