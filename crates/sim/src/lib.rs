//! Physics-based synthetic piles: mtgrasp makes its own labelled data.
//!
//! There is no VMRD annotation data on these machines and only a handful of real Cornell
//! images, so this crate simulates piles of objects with a real physics engine (rapier3d),
//! renders them as an RGB-D camera sees them, labels them exactly, and writes VMRD- or
//! Cornell-layout data sets through `mtgrasp-data`. It is also the world in which the
//! paper's robot experiments (cluttered, stacking, invisible-target scenes) are replayed:
//! the robot, its trials and their table are the crate above, `mtgrasp-closed-loop`, which
//! builds on [`world::PileWorld`], [`render`], [`labels`] and [`grasp`]; this crate knows
//! nothing of networks, post-processing or drawing.
//!
//! The simulator's unit is a *pile* ([`pile`]): objects on a table, their world state and
//! their exact labels, written as one sample of a data set. *Scene* means
//! `mtgrasp_scene::Scene`, what the post-processing makes of a network's predictions.
//!
//! Pipeline of one pile ([`pile::generate_pile`]):
//! 1. choose a kind ([`PileKind`]) and objects from the [`library`] (one procedural family
//!    per VMRD class, built from convex primitives, with per-class sizes and textures);
//! 2. drop them on the table and step [`world::PileWorld`] until at rest (bounded);
//! 3. ray-cast an RGB-D [`render::Frame`] from a RealSense-like [`camera::Camera`]: depth,
//!    instance ids, normals, shaded colour with sensor noise, depth holes;
//! 4. label: visible-part boxes ([`labels::visibility`]), "lies on" relations from the
//!    contact graph ([`labels::relations`], [`labels::LiesOn`]), top-down parallel-jaw grasps
//!    ([`grasp::sample_grasps`]);
//! 5. keep the full world state ([`pile::PileState`]) so the pile can be rendered or
//!    simulated again.
//!
//! [`output`] writes many piles in parallel (rayon across piles, each pile
//! single-threaded), byte-identical for a given seed on any thread count.
//!
//! Decisions the issue leaves open (the numbers are defaults; all are configurable):
//! - World frame `z` up, table top at `z = 0`; metres, radians; camera frame OpenCV.
//! - Pixel coordinates: the centre of pixel `(i, j)` is at `(i, j)`; boxes are inclusive
//!   pixel indices of the visible mask, 0-based in memory (VOC 1-based on disk).
//! - An object seen on fewer than 30 pixels is not annotated (a fully covered target is
//!   absent from the annotation, present in the world JSON); one with less than 15 % of
//!   its footprint visible is annotated `difficult`.
//! - "B lies on A": parts touch within 3 mm, the contact normal is within 45 deg of
//!   vertical, and B's centre of mass is higher (which makes the graph acyclic). Relations
//!   to objects that are not annotated are left out of the VMRD files.
//! - Grasps: gripper 10 cm max opening, 2 cm jaws, 8 mm fingers, 5 cm finger
//!   length, opening = width of the grasped stretch + 8 mm per side (a tape or cup can
//!   be grasped across its wall with one finger inside); fingertips 1.5 cm below the
//!   seen surface point, deeper (to 4 cm) when that fails; friction 0.5; up to 10
//!   positives per object from 48 candidates. See [`grasp`] for the exact checks.
//!   Objects wider than the gripper in every direction (big towels, sheets of paper) get
//!   no grasp: that is what the gripper can do.
//! - Unsettled piles or piles that miss their kind are retried with a new draw up to
//!   4 times; the last try is kept and flagged in its JSON and in the summary.
//! - Mixed piles are cluttered / stacking / invisible with weights 0.4 / 0.4 / 0.2.
//! - Classes: every VMRD class by default; [`PileConfig::classes`] restricts the draw to a
//!   subset (a smaller problem, e.g. for a quick demo), the data set still listing all 31
//!   classes. Invisible (and mixed) piles then need a cover and a hideable class in it.
//! - Cornell output: single-object piles of objects that fit the gripper, 4 images per
//!   physical object (for object-wise splits), positives and 4 negatives per image
//!   (`cneg`: rejected candidates that touch the object); a view with no kept grasp is
//!   redrawn. Depth is stored as the Euclidean distance from the camera centre, like the
//!   GG-CNN preprocessing of Cornell; VMRD depth is z-depth in millimetres.
//! - Camera: RealSense D435 colour intrinsics (fx = fy = 615 px at 640x480, scaled with
//!   the image size), 0.45-0.60 m above piles and 0.30-0.38 m above single objects,
//!   tilted up to 8 deg, random yaw.
//!
//! Speed (criterion `benches/synth.rs`, and `mtgrasp synth` prints scenes/s): about 35 ms
//! to generate and 25 ms to encode and write one 640x480 pile on one core of the
//! development machine; 2,000 mixed piles take about a minute on 2 cores.

mod error;

pub mod camera;
pub mod grasp;
pub mod labels;
pub mod library;
pub mod output;
pub mod pile;
pub mod placed;
pub mod render;
pub mod rng;
pub mod shapes;
pub mod texture;
pub mod world;

#[cfg(any(test, feature = "testing"))]
pub mod test_support;

pub use error::SimError;
pub use output::{PileReport, SynthOptions, SynthSummary, synthesize};
pub use pile::{GeneratedPile, PileConfig, PileKind, PileState, class_indices, generate_pile};
