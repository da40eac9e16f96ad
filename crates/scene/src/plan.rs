//! The pick order that reaches a target object: the sequence a robot executes.
//!
//! - **Target visible**: everything lying on the target (directly or through other
//!   objects) is removed first, top-most first, then the target is picked. When several
//!   objects have the target's class, the one with the fewest objects on top is chosen
//!   (then the higher score, then the lower index). Among objects free at the same time,
//!   the higher detection score goes first.
//! - **Target not visible** (the paper's invisible scene): the plan says so and proposes
//!   what to remove to uncover it. With `last_seen` (the target's box in an earlier
//!   frame), the candidate is the object whose box overlaps it most (by area; on a tie
//!   the one higher in its pile, the fewest picks to look under, then the higher score);
//!   otherwise, or when nothing overlaps it, a top-most object: one with a paired grasp
//!   (what the robot cannot grasp it cannot remove), then the one on the highest pile,
//!   then the largest box (it hides the most), then the best score. The steps
//!   remove what lies on the candidate, then the candidate. After executing the first
//!   step the robot re-detects and plans again, until the target shows.

use crate::SceneError;
use crate::graph::{DroppedRelation, RelationGraph};
use crate::scene::Scene;
use mtgrasp_geometry::BBox;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// What to pick: a class name or an object index in the scene.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Target {
    /// An object index into [`Scene::objects`].
    Index(usize),
    /// A class name, compared lower-cased and trimmed.
    Class(String),
}

impl FromStr for Target {
    type Err = String;

    /// A non-negative integer is an index; anything else a class name.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        if t.is_empty() {
            return Err("empty target: give a class name or an object index".into());
        }
        Ok(match t.parse::<usize>() {
            Ok(i) => Self::Index(i),
            Err(_) => Self::Class(t.to_string()),
        })
    }
}

impl Target {
    /// Checks a class target against the classes that can be detected (`known`, compared
    /// lower-cased and trimmed, as [`Scene::objects_of_class`] does): one of them passes,
    /// anything else is [`SceneError::UnknownTargetClass`] listing them. An index target
    /// passes here; it is checked against each image's objects when planning
    /// ([`SceneError::TargetOutOfRange`]). Every command that takes `--target` checks it
    /// this way before any work.
    pub fn check_known(&self, known: &[impl AsRef<str>]) -> Result<(), SceneError> {
        let Self::Class(c) = self else {
            return Ok(());
        };
        let key = c.trim().to_lowercase();
        if known
            .iter()
            .any(|k| k.as_ref().trim().to_lowercase() == key)
        {
            return Ok(());
        }
        let known = if known.is_empty() {
            "the network detects no object classes (grasp detection only): give an object index"
                .to_string()
        } else {
            let names: Vec<&str> = known.iter().map(|k| k.as_ref()).collect();
            format!("known classes: {}", names.join(", "))
        };
        Err(SceneError::UnknownTargetClass {
            class: c.trim().to_string(),
            known,
        })
    }
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Index(i) => write!(f, "object {i}"),
            Self::Class(c) => write!(f, "\"{c}\""),
        }
    }
}

/// Why a step is in the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepReason {
    /// It lies on the target, directly or through other objects.
    AboveTarget,
    /// The target itself.
    Target,
    /// Target not visible: it lies on the object chosen to uncover the target.
    AboveCandidate,
    /// Target not visible: it overlaps most where the target was last seen.
    CoversLastSeen,
    /// Target not visible: a top-most object, the most likely to hide the target.
    TopMost,
}

impl StepReason {
    /// The reason in words.
    pub fn describe(self) -> &'static str {
        match self {
            Self::AboveTarget => "lies on the target",
            Self::Target => "the target",
            Self::AboveCandidate => "lies on the object to remove",
            Self::CoversLastSeen => "covers where the target was last seen",
            Self::TopMost => "top-most object, may hide the target",
        }
    }
}

/// One pick of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PickStep {
    /// Index into the scene's objects.
    pub object: usize,
    /// The object's class.
    pub class: String,
    /// The object's detection score.
    pub score: f32,
    /// Corners `[[x, y]; 4]` of its paired grasp (`p0 -> p1` the opening), or `null`
    /// when no grasp was paired (the robot cannot execute this step as is).
    pub grasp: Option<[[f64; 2]; 4]>,
    /// The paired grasp's score.
    pub grasp_score: Option<f32>,
    /// Why this object is picked.
    pub reason: StepReason,
}

/// The pick sequence for one image. Serialises to
/// `{"image", "target", "target_visible", "target_object", "order", "steps",
/// "dropped_relations"}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PickPlan {
    /// The image id.
    pub image: String,
    /// What was asked for.
    pub target: Target,
    /// Whether the target was detected.
    pub target_visible: bool,
    /// The chosen target object, when visible.
    pub target_object: Option<usize>,
    /// Object indices in pick order (the steps' `object`s).
    pub order: Vec<usize>,
    /// The picks, in order.
    pub steps: Vec<PickStep>,
    /// Relations dropped to break cycles before planning, with their cycles.
    pub dropped_relations: Vec<DroppedRelation>,
}

impl PickPlan {
    /// The plan with every object index `i` replaced by `map[i]`: the indices of the scene
    /// a plan was made on mapped to another numbering, e.g. the indices of the predictions
    /// record that [`Scene::confident`] filtered. Indices outside `map` are
    /// kept as they are.
    pub fn map_objects(mut self, map: &[usize]) -> Self {
        let m = |i: &mut usize| *i = map.get(*i).copied().unwrap_or(*i);
        self.target_object.iter_mut().for_each(m);
        self.order.iter_mut().for_each(m);
        self.steps.iter_mut().for_each(|s| m(&mut s.object));
        if let Target::Index(i) = &mut self.target {
            m(i);
        }
        for d in &mut self.dropped_relations {
            m(&mut d.relation.parent);
            m(&mut d.relation.child);
            d.cycle.iter_mut().for_each(m);
        }
        self
    }
}

/// The gate of plans and pictures for a network without a calibration: Darknet's detection
/// threshold (`-thresh 0.25`). The front doors (`predict`, `sim-bench`, `serve`, `ros2`)
/// all default to it.
pub const DEFAULT_MIN_SCORE: f32 = 0.25;

/// The two gates of a plan ([`ConfidentView::with_gates`]): objects (and the loose grasps
/// shown) scoring above `objects`, and an object's paired grasp scoring above `grasps`. A
/// calibrated network brings its own (`calibration.toml`); the default is
/// [`DEFAULT_MIN_SCORE`] for both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gates {
    /// The objects' gate.
    pub objects: f32,
    /// The paired grasps' gate.
    pub grasps: f32,
}

impl Default for Gates {
    fn default() -> Self {
        Self {
            objects: DEFAULT_MIN_SCORE,
            grasps: DEFAULT_MIN_SCORE,
        }
    }
}

impl Gates {
    /// These gates, or, when the user gives one (`--min-score`, a request's `min_score`),
    /// that score for both.
    pub fn with_min_score(self, min_score: Option<f32>) -> Self {
        min_score.map_or(self, |m| Self {
            objects: m,
            grasps: m,
        })
    }
}

/// The confident view of a post-processed scene, what a robot should act on and a picture
/// should show: the objects and grasps scoring above `min_score` ([`Scene::confident`]),
/// and the map from the view's object indices to the full scene's. This is the one
/// implementation that `mtgrasp predict`, `plan` and `draw` share, so a plan made by
/// `predict` and one made by `plan --pred` on its predictions file are the same.
#[derive(Debug, Clone)]
pub struct ConfidentView<'a> {
    /// The full scene (every detection above the evaluation thresholds).
    pub full: &'a Scene,
    /// The confident part, re-indexed.
    pub scene: Scene,
    /// For each object of [`ConfidentView::scene`], its index in [`ConfidentView::full`].
    pub original: Vec<usize>,
    /// The objects' threshold (and the grasps', unless [`ConfidentView::with_gates`] set
    /// another).
    pub min_score: f32,
    /// The paired grasps' threshold.
    pub grasp_min_score: f32,
}

impl<'a> ConfidentView<'a> {
    /// The view of `full` at `min_score`, which must be in `[0, 1]` (0 keeps everything).
    pub fn new(full: &'a Scene, min_score: f32) -> Result<Self, SceneError> {
        Self::with_gates(full, min_score, min_score)
    }

    /// The view of `full` with objects (and the scene's grasp list) above `min_score`, and
    /// each kept object's paired grasp above `grasp_min_score` (both in `[0, 1]`): a
    /// network calibrated to plan with an object's best paired grasp even when that grasp
    /// scores lower than the objects' gate (`calibration.toml`'s `grasp_min_score`), while
    /// the loose grasps shown and answered stay at the objects' gate.
    pub fn with_gates(
        full: &'a Scene,
        min_score: f32,
        grasp_min_score: f32,
    ) -> Result<Self, SceneError> {
        for (flag, v) in [
            ("--min-score", min_score),
            ("--grasp-min-score", grasp_min_score),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(SceneError::InvalidConfig(format!(
                    "{flag} must be in [0, 1], got {v}"
                )));
            }
        }
        let (scene, original) = full.confident(min_score, grasp_min_score);
        Ok(Self {
            full,
            scene,
            original,
            min_score,
            grasp_min_score,
        })
    }

    /// `target` in the view's numbering. A class target is unchanged; an index into the
    /// full scene maps to its place in the view, and is an error when that object scores
    /// too low to be in it. An index past the full scene's objects is kept, so that the
    /// planner reports it.
    pub fn target(&self, target: &Target) -> Result<Target, SceneError> {
        let Target::Index(i) = target else {
            return Ok(target.clone());
        };
        let Some(o) = self.full.objects.get(*i) else {
            return Ok(Target::Index(*i));
        };
        match self.original.iter().position(|j| j == i) {
            Some(k) => Ok(Target::Index(k)),
            None => Err(SceneError::TargetNotConfident {
                index: *i,
                class: o.class.clone(),
                score: o.score,
                min_score: self.min_score,
            }),
        }
    }

    /// The pick plan for `target` (numbered as in the full scene) in the view, in the
    /// view's numbering (what [`crate::draw::draw_scene`] draws on the view); map it back
    /// with [`PickPlan::map_objects`]`(&self.original)` for the full scene's numbering.
    pub fn plan(
        &self,
        image: &str,
        target: &Target,
        last_seen: Option<&BBox>,
    ) -> Result<PickPlan, SceneError> {
        plan_pick(&self.scene, image, &self.target(target)?, last_seen)
    }
}

/// Plans the picks that reach `target` in `scene` (see the module documentation).
/// `last_seen` is where the target was seen in an earlier frame, if known. Errors when an
/// index target does not exist, or when the scene's relations are invalid.
pub fn plan_pick(
    scene: &Scene,
    image: &str,
    target: &Target,
    last_seen: Option<&BBox>,
) -> Result<PickPlan, SceneError> {
    let graph = scene.graph()?;
    let mut dropped = scene.dropped_relations.clone();
    dropped.extend(graph.dropped().iter().cloned());
    let score = |i: usize| scene.objects[i].score;

    let target_object = match target {
        Target::Index(i) => {
            if *i >= scene.objects.len() {
                return Err(SceneError::TargetOutOfRange {
                    index: *i,
                    objects: scene.objects.len(),
                });
            }
            Some(*i)
        }
        Target::Class(c) => scene.objects_of_class(c).into_iter().min_by(|&a, &b| {
            let (na, nb) = (graph.above(a).len(), graph.above(b).len());
            na.cmp(&nb)
                .then(score(b).total_cmp(&score(a)))
                .then(a.cmp(&b))
        }),
    };

    let mut picks: Vec<(usize, StepReason)> = Vec::new();
    match target_object {
        Some(t) => {
            let above = graph.removal_order(&graph.above(t), score);
            picks.extend(above.into_iter().map(|i| (i, StepReason::AboveTarget)));
            picks.push((t, StepReason::Target));
        }
        None => {
            if let Some((c, reason)) = uncovering_candidate(scene, &graph, last_seen) {
                let above = graph.removal_order(&graph.above(c), score);
                picks.extend(above.into_iter().map(|i| (i, StepReason::AboveCandidate)));
                picks.push((c, reason));
            }
        }
    }

    let steps = picks
        .into_iter()
        .map(|(i, reason)| {
            let o = &scene.objects[i];
            PickStep {
                object: i,
                class: o.class.clone(),
                score: o.score,
                grasp: o.grasp.as_ref().map(|g| g.corners.map(|p| [p.x, p.y])),
                grasp_score: o.grasp.as_ref().map(|g| g.score),
                reason,
            }
        })
        .collect::<Vec<_>>();
    Ok(PickPlan {
        image: image.to_string(),
        target: target.clone(),
        target_visible: target_object.is_some(),
        target_object,
        order: steps.iter().map(|s| s.object).collect(),
        steps,
        dropped_relations: dropped,
    })
}

/// The object to remove to uncover an invisible target, and why.
fn uncovering_candidate(
    scene: &Scene,
    graph: &RelationGraph,
    last_seen: Option<&BBox>,
) -> Option<(usize, StepReason)> {
    let objects = &scene.objects;
    if let Some(seen) = last_seen {
        let overlap: Vec<f64> = objects.iter().map(|o| o.bbox.intersection(seen)).collect();
        let best = (0..objects.len())
            .filter(|&i| overlap[i] > 0.0)
            .min_by(|&a, &b| {
                overlap[b]
                    .total_cmp(&overlap[a])
                    .then(graph.height(b).cmp(&graph.height(a)))
                    .then(objects[b].score.total_cmp(&objects[a].score))
                    .then(a.cmp(&b))
            });
        if let Some(i) = best {
            return Some((i, StepReason::CoversLastSeen));
        }
    }
    // A cover the robot can grasp first: an object with no paired grasp cannot be
    // removed, so it is proposed only when no top-most object has one.
    let graspable = |i: usize| objects[i].grasp.is_some();
    graph
        .top_most()
        .into_iter()
        .min_by(|&a, &b| {
            graspable(b)
                .cmp(&graspable(a))
                .then(graph.height(b).cmp(&graph.height(a)))
                .then(objects[b].bbox.area().total_cmp(&objects[a].bbox.area()))
                .then(objects[b].score.total_cmp(&objects[a].score))
                .then(a.cmp(&b))
        })
        .map(|i| (i, StepReason::TopMost))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Relation;
    use crate::scene::{SceneGrasp, SceneObject};
    use mtgrasp_geometry::GraspRect;

    #[test]
    fn target_check_known_accepts_known_classes_and_indices_only() {
        let known = ["mug", "Box"];
        assert!(Target::Class(" MUG ".into()).check_known(&known).is_ok());
        assert!(Target::Class("box".into()).check_known(&known).is_ok());
        assert!(Target::Index(99).check_known(&known).is_ok());
        let e = Target::Class("mugg".into())
            .check_known(&known)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown target class \"mugg\"; known classes: mug, Box"
        );
        let none: [&str; 0] = [];
        let e = Target::Class("mug".into()).check_known(&none).unwrap_err();
        assert!(e.to_string().contains("give an object index"), "{e}");
    }

    fn object(class: &str, b: [f64; 4], score: f32) -> SceneObject {
        SceneObject {
            bbox: BBox::new(b[0], b[1], b[2], b[3]),
            class: class.into(),
            score,
            grasp: Some(SceneGrasp::from_rect(
                &GraspRect::new((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0, 20.0, 8.0, 0.0),
                0.8,
                Some(class.into()),
            )),
            children: vec![],
            parents: vec![],
        }
    }

    fn scene(objects: Vec<SceneObject>, rel: &[(usize, usize)]) -> Scene {
        let graph = RelationGraph::new(
            objects.len(),
            rel.iter().map(|&(parent, child)| Relation {
                parent,
                child,
                score: 0.9,
            }),
        )
        .unwrap();
        Scene {
            objects,
            grasps: vec![],
            relations: graph.relations().to_vec(),
            dropped_relations: graph.dropped().to_vec(),
        }
    }

    fn class(c: &str) -> Target {
        Target::Class(c.into())
    }

    #[test]
    fn two_stacked_objects() {
        // An apple (1) on a notebook (0).
        let s = scene(
            vec![
                object("notebook", [0.0, 0.0, 200.0, 150.0], 0.9),
                object("apple", [50.0, 50.0, 100.0, 100.0], 0.8),
            ],
            &[(0, 1)],
        );
        let p = plan_pick(&s, "img", &class("notebook"), None).unwrap();
        assert!(p.target_visible);
        assert_eq!(p.order, vec![1, 0]);
        assert_eq!(p.steps[0].reason, StepReason::AboveTarget);
        assert_eq!(p.steps[1].reason, StepReason::Target);
        assert!(p.steps[0].grasp.is_some());
        // The apple is free: picked directly.
        let p = plan_pick(&s, "img", &class("Apple"), None).unwrap();
        assert_eq!(p.order, vec![1]);
        let p = plan_pick(&s, "img", &Target::Index(0), None).unwrap();
        assert_eq!(p.order, vec![1, 0]);
    }

    #[test]
    fn three_level_stack() {
        // knife (2) on toothpaste (1) on box (0), plus a loose cup (3).
        let s = scene(
            vec![
                object("box", [0.0, 0.0, 300.0, 300.0], 0.9),
                object("toothpaste", [50.0, 50.0, 200.0, 100.0], 0.8),
                object("knife", [60.0, 60.0, 180.0, 80.0], 0.7),
                object("cup", [400.0, 0.0, 450.0, 50.0], 0.95),
            ],
            &[(0, 1), (1, 2)],
        );
        let p = plan_pick(&s, "img", &class("box"), None).unwrap();
        assert_eq!(p.order, vec![2, 1, 0]);
        let p = plan_pick(&s, "img", &class("toothpaste"), None).unwrap();
        assert_eq!(p.order, vec![2, 1]);
    }

    #[test]
    fn same_class_target_prefers_the_free_one() {
        // Two apples; apple 1 is under a book, apple 2 is free but scores lower.
        let s = scene(
            vec![
                object("notebook", [0.0, 0.0, 100.0, 100.0], 0.9),
                object("apple", [10.0, 10.0, 50.0, 50.0], 0.9),
                object("apple", [300.0, 300.0, 340.0, 340.0], 0.5),
            ],
            &[(1, 0)],
        );
        let p = plan_pick(&s, "img", &class("apple"), None).unwrap();
        assert_eq!(p.target_object, Some(2));
        assert_eq!(p.order, vec![2]);
        // By index, the covered one: the notebook goes first.
        let p = plan_pick(&s, "img", &Target::Index(1), None).unwrap();
        assert_eq!(p.order, vec![0, 1]);
    }

    #[test]
    fn target_hidden_under_two_objects() {
        // The target (a watch) is not detected; where it was last seen, a wallet (1) lies
        // under a pen (2); a large towel (0) elsewhere.
        let s = scene(
            vec![
                object("towel", [300.0, 0.0, 600.0, 300.0], 0.9),
                object("wallet", [0.0, 0.0, 120.0, 80.0], 0.8),
                object("pen", [10.0, 30.0, 110.0, 45.0], 0.7),
            ],
            &[(1, 2)],
        );
        let seen = BBox::new(20.0, 20.0, 60.0, 60.0);
        let p = plan_pick(&s, "img", &class("watch"), Some(&seen)).unwrap();
        assert!(!p.target_visible && p.target_object.is_none());
        assert_eq!(p.order, vec![2, 1]);
        assert_eq!(p.steps[0].reason, StepReason::AboveCandidate);
        assert_eq!(p.steps[1].reason, StepReason::CoversLastSeen);
        // Without a last-seen box: the top of the highest pile (the pen, on the wallet).
        let p = plan_pick(&s, "img", &class("watch"), None).unwrap();
        assert_eq!(p.order, vec![2]);
        assert_eq!(p.steps[0].reason, StepReason::TopMost);
        // A last-seen box nothing overlaps: falls back to the top-most object.
        let far = BBox::new(900.0, 900.0, 950.0, 950.0);
        let p = plan_pick(&s, "img", &class("watch"), Some(&far)).unwrap();
        assert_eq!(p.order, vec![2]);
    }

    #[test]
    fn invisible_target_without_relations_picks_the_largest_top_object() {
        let s = scene(
            vec![
                object("pen", [0.0, 0.0, 100.0, 10.0], 0.9),
                object("towel", [200.0, 0.0, 400.0, 200.0], 0.6),
            ],
            &[],
        );
        let p = plan_pick(&s, "img", &class("watch"), None).unwrap();
        assert_eq!(p.order, vec![1]);
    }

    #[test]
    fn invisible_target_prefers_a_top_object_the_robot_can_grasp() {
        let mut towel = object("towel", [200.0, 0.0, 400.0, 200.0], 0.6);
        towel.grasp = None;
        let s = scene(
            vec![object("pen", [0.0, 0.0, 100.0, 10.0], 0.9), towel],
            &[],
        );
        let p = plan_pick(&s, "img", &class("watch"), None).unwrap();
        assert_eq!(p.order, vec![0], "the towel is larger but has no grasp");
        // With no graspable top object at all, the rule falls back to the largest.
        let mut pen = object("pen", [0.0, 0.0, 100.0, 10.0], 0.9);
        pen.grasp = None;
        let mut towel = object("towel", [200.0, 0.0, 400.0, 200.0], 0.6);
        towel.grasp = None;
        let s = scene(vec![pen, towel], &[]);
        assert_eq!(
            plan_pick(&s, "img", &class("watch"), None).unwrap().order,
            vec![1]
        );
    }

    #[test]
    fn no_detections_and_bad_index() {
        let s = Scene::default();
        let p = plan_pick(&s, "img", &class("cup"), None).unwrap();
        assert!(!p.target_visible && p.order.is_empty() && p.steps.is_empty());
        let e = plan_pick(&s, "img", &Target::Index(0), None).unwrap_err();
        assert_eq!(
            e,
            SceneError::TargetOutOfRange {
                index: 0,
                objects: 0
            }
        );
    }

    #[test]
    fn cycle_in_the_scene_is_reported_in_the_plan() {
        // A (0) and B (1) each claim the other is on top; 0 -> 1 is stronger.
        let s = Scene::from_record(&{
            let mut r = scene(
                vec![
                    object("box", [0.0, 0.0, 100.0, 100.0], 0.9),
                    object("box", [20.0, 20.0, 80.0, 80.0], 0.8),
                ],
                &[],
            )
            .to_record("img");
            r.relations = vec![
                crate::PredRelation {
                    parent: 0,
                    child: 1,
                    score: 0.9,
                },
                crate::PredRelation {
                    parent: 1,
                    child: 0,
                    score: 0.4,
                },
            ];
            r
        })
        .unwrap();
        let p = plan_pick(&s, "img", &Target::Index(0), None).unwrap();
        assert_eq!(p.order, vec![1, 0]);
        assert_eq!(p.dropped_relations.len(), 1);
        assert_eq!(p.dropped_relations[0].relation.parent, 1);
    }

    #[test]
    fn json_shape() {
        let s = scene(
            vec![
                object("notebook", [0.0, 0.0, 200.0, 150.0], 0.9),
                object("apple", [50.0, 50.0, 100.0, 100.0], 0.8),
            ],
            &[(0, 1)],
        );
        let p = plan_pick(&s, "00001", &class("notebook"), None).unwrap();
        let v = serde_json::to_value(&p).unwrap();
        assert_eq!(v["image"], "00001");
        assert_eq!(v["target_visible"], true);
        assert_eq!(v["order"], serde_json::json!([1, 0]));
        assert_eq!(v["steps"][0]["reason"], "above_target");
        assert_eq!(v["steps"][1]["class"], "notebook");
        assert_eq!(v["steps"][1]["grasp"].as_array().unwrap().len(), 4);
        assert_eq!(v["target"], "notebook");
        let back: PickPlan = serde_json::from_value(v).unwrap();
        assert_eq!(back.order, p.order);
        assert_eq!("3".parse::<Target>().unwrap(), Target::Index(3));
        assert_eq!(" cup ".parse::<Target>().unwrap(), class("cup"));
        assert!("  ".parse::<Target>().is_err());
    }
}
