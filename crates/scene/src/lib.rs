//! Everything after the network and before the robot, free of tensors.
//!
//! - typed raw detections from the network, [`ObjectDet`] and [`GraspDet`] (re-exported
//!   from `mtgrasp-detections`, which the network stack links without this crate);
//! - the paper's post-processing ([`postprocess()`], one [`PostprocessConfig`]): score
//!   filter, per-class NMS for objects, rotated NMS for grasps, grouping by class, pairing
//!   each object with its best same-class grasp, and the relation graph from the children
//!   classes (CC); the result is a typed [`Scene`], convertible to and from a
//!   [`PredictionRecord`];
//! - the relation graph "B lies on A" with deterministic cycle breaking ([`graph`]) and
//!   the pick order for a target, including the invisible-target case ([`plan`]);
//! - the predictions file of SPEC section 6 ([`predictions`]): JSON Lines reader / writer;
//! - drawing detections, grasps, relations and pick order on an image, and ground-truth
//!   samples ([`draw`]).
//!
//! Because it has no tensors it is tested on hand-made detections.
//!
//! # Decisions the paper leaves open
//! - Pairing overlap: the paper's IoU of object box and grasp rectangle is the default
//!   ([`PairingOverlap::Iou`], threshold 0.01); intersection over grasp area is offered
//!   ([`PairingOverlap::IntersectionOverGrasp`], suggested threshold 0.5). The grasp's
//!   oriented rectangle (not its enclosing box) is intersected exactly with the object box.
//!   Grasps are not consumed by pairing.
//! - Grasp NMS is per grasp class (rotated polygon IoU, suppress above 0.3); objects: per
//!   class, continuous box IoU above 0.3, score `> 0.01`, at most 100 (the reference).
//! - Relations: for object A and CC class `c` (score `> 0.5`), the child is the other
//!   object of class `c` with the largest box IoU with A (`> 0`); the "none" entry never
//!   makes an edge; FC only with `use_fc`. Cycles: edges inserted strongest first, an edge
//!   closing a cycle is dropped (it is the weakest of that cycle) and reported.
//! - Pick order: see [`plan`] (the target of a class with the fewest objects on top;
//!   invisible target: the object overlapping the last-seen box most, else the top of the
//!   highest pile, then the largest box).
//! - Drawing: a GD-only scene draws its best grasp at full strength; ground-truth negative
//!   grasps are drawn faint.

pub mod draw;
mod error;
pub mod graph;
pub mod plan;
pub mod postprocess;
pub mod predictions;
pub mod scene;

pub use error::SceneError;
pub use graph::{DroppedRelation, Relation, RelationGraph};
pub use mtgrasp_detections::{GraspDet, ObjectDet};
pub use plan::{
    ConfidentView, DEFAULT_MIN_SCORE, Gates, PickPlan, PickStep, StepReason, Target, plan_pick,
};
pub use postprocess::{PairingOverlap, PostprocessConfig, RelationOverlap, postprocess};
pub use predictions::{
    PairedGrasp, PredGrasp, PredObject, PredRelation, PredictionRecord, PredictionsError,
    read_predictions, write_predictions,
};
pub use scene::{Scene, SceneGrasp, SceneObject};
