//! The closed loop: the paper's robot experiments replayed in the simulator, closed-loop
//! target picking out of cluttered (CS), stacked (SS) and hidden-target (IS) piles.
//!
//! Its one job is the loop around a perception: camera frame in, plan, gripper pose,
//! grasp in physics, the world changed, again. It leaves the world, the piles, rendering
//! and labels to `mtgrasp-sim` (which knows nothing of networks or plans), planning to
//! `mtgrasp-scene`, and the perception itself to whoever plugs one in (the CLI wires the
//! trained network of `mtgrasp-infer` in as one); it has no tensors.
//!
//! - [`robot`]: the simulated gripper, which turns a grasp rectangle into a world pose
//!   ([`robot::command_from_rect`]) and executes it in the pile's rapier world
//!   ([`robot::execute`]).
//! - The bench (this module): tasks ([`Task`]), settings ([`BenchConfig`]), the
//!   [`Perception`] trait and ground truth as one ([`Oracle`]), trials ([`run_trial`],
//!   [`run_trials`]), the run's folder ([`Journal`], [`RunSettings`]) and the paper's table
//!   ([`summarise`], [`table_text`]).
//!
//! A trial ([`run_trial`], `trial.rs`) draws a pile and a target from its seed, then loops:
//! render the RGB-D frame, run a [`Perception`] (the trained model, ground truth
//! ([`Oracle`]), a baseline; the CLI plugs them in), plan with `mtgrasp_scene`'s
//! [`mtgrasp_scene::ConfidentView`] (the invisible-target rule included), turn the first
//! pick's grasp rectangle into a gripper pose ([`robot::command_from_rect`]) and
//! execute it in physics ([`robot::execute`]), until the target is picked or a
//! failure rule ends the trial.
//!
//! # The tasks
//! - **CS** (3-5 objects, target not covered): success when the first grasp of the target
//!   lifts it (objects removed before it are allowed; they cost moves).
//! - **SS** (2-4 objects, the target has something on it): success when the target is
//!   lifted with nothing lying on it; grasping it while covered is a failure, even when
//!   the lift succeeds.
//! - **IS** (3-5 objects, the target fully hidden): while the target is not detected, the
//!   planner's invisible-target rule says what to remove; success when the target is
//!   detected, then lifted with nothing on it.
//!
//! A trial fails after `max_failures_in_a_row` (2) failed grasps in a row, after
//! `max_moves` (10) moves, when the robot lifts an object that it did not mean to (the
//! object planned is matched to the world by the best box IoU of its detection with the
//! objects' visible boxes), when the target leaves the table, or when the plan is empty.
//! "Covered" is read off the world's contact graph ([`mtgrasp_sim::labels::relations`]), not
//! off the perception.
//!
//! Piles come from [`mtgrasp_sim::generate_pile`] with the bench's gripper (labels and robot
//! share its opening); a drawn pile is redrawn (the next pile index, bounded) when it
//! did not settle, misses its kind, holds an object that fits the gripper in no
//! direction and cannot be pinched or grasped across a wall from above (a cup on its
//! side: [`fits_gripper`]), holds an annotated object without one kept grasp label (VMRD
//! labels grasps on every object it annotates; a box lying tilted across others can be
//! wider than the opening along every top-down closing line), or gives no target whose
//! class is unique in it. The labels' gripper is the robot's: one
//! [`mtgrasp_sim::grasp::GripperConfig`] ([`BenchConfig::gripper`], the pile's) gives the
//! fingers, the opening and the descent to both (the robot's fingertips go `grasp_depth`
//! below the seen surface, and the labels' `max_grasp_depth` is the same, so that a
//! label's fingertips are where the robot's go).

pub mod export;
mod journal;
pub mod robot;
mod table;
mod trial;

pub use journal::{
    Journal, RUN_FILE, RunSettings, StoredTrial, TRIALS_FILE, read_run_file, write_run_file,
    write_trials,
};
pub use table::{CellResult, VariantSummary, paper_reference, summarise, table_text};
pub use trial::{StepRecord, TrialRecord, TrialSpec, run_trial, trial_specs};

use crate::robot::RobotConfig;
use mtgrasp_geometry::GraspRect;
use mtgrasp_scene::{Relation, Scene, SceneGrasp, SceneObject};
use mtgrasp_sim::SimError;
use mtgrasp_sim::camera::{Camera, CameraModel};
use mtgrasp_sim::grasp::{Grasp3d, GraspKind, GripperConfig, is_pinchable};
use mtgrasp_sim::labels::{LiesOn, Visibility};
use mtgrasp_sim::pile::{PileConfig, class_indices};
use mtgrasp_sim::render::Frame;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// One of the paper's three tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Cluttered scenes, target not covered.
    Cs,
    /// Stacked scenes, target under the others.
    Ss,
    /// Invisible target, fully hidden.
    Is,
}

impl Task {
    /// All three, in the paper's order.
    pub const ALL: [Task; 3] = [Task::Cs, Task::Ss, Task::Is];

    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Task::Cs => "cs",
            Task::Ss => "ss",
            Task::Is => "is",
        }
    }

    /// The object counts of the paper's table for this task.
    pub fn object_counts(self) -> std::ops::RangeInclusive<u32> {
        match self {
            Task::Cs | Task::Is => 3..=5,
            Task::Ss => 2..=4,
        }
    }
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Task {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let k = s.trim().to_lowercase();
        Task::ALL
            .into_iter()
            .find(|t| t.name() == k)
            .ok_or_else(|| format!("unknown task {s:?} (cs, ss, is)"))
    }
}

/// The classes piles are drawn from by default: the demo's eight graspable classes and
/// two flat covers that are pinched at their edges.
pub const DEFAULT_CLASSES: [&str; 10] = [
    "box",
    "banana",
    "apple",
    "cup",
    "screwdriver",
    "tape",
    "bottle",
    "umbrella",
    "notebook",
    "towel",
];

/// The classes targets are drawn from by default: the demo's eight, the classes its
/// network learnt. The flat covers of [`DEFAULT_CLASSES`] are in the piles, as obstacles
/// to remove, but never the target: a network that never saw a notebook cannot be asked
/// to find one.
pub const DEFAULT_TARGET_CLASSES: [&str; 8] = [
    "box",
    "banana",
    "apple",
    "cup",
    "screwdriver",
    "tape",
    "bottle",
    "umbrella",
];

/// Most trials per cell.
pub const MAX_TRIALS: u32 = 10_000;

/// Everything a bench run depends on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchConfig {
    /// The tasks.
    pub tasks: Vec<Task>,
    /// Object counts (intersected with each task's counts).
    pub objects: (u32, u32),
    /// Trials per task and object count.
    pub trials: u32,
    /// Run seed: the same seed gives the same trials.
    pub seed: u64,
    /// Moves (grasp attempts) before a trial fails.
    pub max_moves: u32,
    /// Failed grasps in a row that end a trial.
    pub max_failures_in_a_row: u32,
    /// Objects and grasps scoring above this are acted on (the planner's view).
    pub min_score: f32,
    /// Grasps scoring above this are acted on, when set (else [`BenchConfig::min_score`]):
    /// a calibrated network plans with an object's best paired grasp below the objects'
    /// gate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp_min_score: Option<f32>,
    /// How the robot moves (its fingers are the pile's gripper, [`BenchConfig::gripper`]).
    pub robot: RobotConfig,
    /// The piles (kind and object count are set per trial); its `grasps.gripper` is the
    /// one gripper of labels and robot.
    pub pile: PileConfig,
    /// Classes a target may have (VMRD names); `None`: any object of the pile.
    #[serde(default)]
    pub target_classes: Option<Vec<String>>,
}

impl BenchConfig {
    /// The defaults at image size `width x height`: 20 trials, 10 moves, 2 failures,
    /// [`DEFAULT_CLASSES`], the 75 mm gripper ([`GripperConfig::baxter`]).
    pub fn new(width: u32, height: u32) -> Result<Self, SimError> {
        let robot = RobotConfig::default();
        let mut pile = PileConfig::default();
        pile.camera.intrinsics = CameraModel::realsense_d435(width, height);
        pile.classes = Some(class_indices(&DEFAULT_CLASSES)?);
        pile.grasps.gripper = GripperConfig {
            // 4 mm free on each side of the object: a 75 mm gripper takes 67 mm objects.
            clearance: 0.004,
            ..GripperConfig::baxter()
        };
        // More candidates than the data sets use: the oracle needs a grasp on everything
        // that can be grasped.
        pile.grasps.candidates_per_object = 320;
        pile.max_attempts = 6;
        Ok(Self {
            tasks: Task::ALL.to_vec(),
            objects: (2, 5),
            trials: 20,
            seed: 0,
            max_moves: 10,
            max_failures_in_a_row: 2,
            min_score: 0.25,
            grasp_min_score: None,
            robot,
            pile,
            target_classes: Some(DEFAULT_TARGET_CLASSES.map(String::from).to_vec()),
        })
    }

    /// Checks every setting and bounds every count.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.tasks.is_empty() {
            return Err(SimError::invalid("no task given (cs, ss, is)"));
        }
        let (lo, hi) = self.objects;
        if lo == 0 || hi < lo || hi > 20 {
            return Err(SimError::invalid(format!(
                "objects {lo}-{hi}: need 1 <= min <= max <= 20"
            )));
        }
        if self.cells().is_empty() {
            return Err(SimError::invalid(format!(
                "objects {lo}-{hi} meet none of the tasks' counts (cs 3-5, ss 2-4, is 3-5)"
            )));
        }
        if self.trials == 0 || self.trials > MAX_TRIALS {
            return Err(SimError::invalid(format!(
                "trials per cell must be within 1..{MAX_TRIALS}, got {}",
                self.trials
            )));
        }
        if self.max_moves == 0 || self.max_moves > 100 {
            return Err(SimError::invalid("moves per trial must be within 1..100"));
        }
        if self.max_failures_in_a_row == 0 || self.max_failures_in_a_row > 100 {
            return Err(SimError::invalid("failures in a row must be within 1..100"));
        }
        if !(0.0..=1.0).contains(&self.min_score) {
            return Err(SimError::invalid("min score must be within 0..1"));
        }
        if let Some(g) = self.grasp_min_score
            && !(0.0..=1.0).contains(&g)
        {
            return Err(SimError::invalid("grasp min score must be within 0..1"));
        }
        self.robot.validate(self.gripper())?;
        self.pile.validate()
    }

    /// The one gripper of the run: the labels' (`pile.grasps.gripper`) and the robot's.
    pub fn gripper(&self) -> &GripperConfig {
        &self.pile.grasps.gripper
    }

    /// The `(task, object count)` cells of the run, in table order.
    pub fn cells(&self) -> Vec<(Task, u32)> {
        let mut tasks = self.tasks.clone();
        tasks.sort();
        tasks.dedup();
        let (lo, hi) = self.objects;
        tasks
            .into_iter()
            .flat_map(|t| {
                t.object_counts()
                    .filter(move |n| (lo..=hi).contains(n))
                    .map(move |n| (t, n))
            })
            .collect()
    }
}

/// What the world holds at one step, as labels: the oracle reads it; the trial loop
/// uses it to match detections to objects. Indices are those of the objects still on the
/// table, in pile order.
#[derive(Debug, Clone)]
pub struct Truth {
    /// Class name of each object.
    pub classes: Vec<String>,
    /// What the camera sees of each object.
    pub visibility: Vec<Visibility>,
    /// "Lies on" relations of the contact graph.
    pub relations: Vec<LiesOn>,
    /// Kept grasps (when the perception asked for them, else empty).
    pub grasps: Vec<Grasp3d>,
    /// Each object's centre of mass, world, metres.
    pub centres: Vec<[f32; 3]>,
}

/// What a perception gets at each step.
pub struct Observation<'a> {
    /// The rendered RGB-D frame: `rgb` and `sensor_depth` are what a camera gives (the
    /// exact channels and instance ids are ground truth).
    pub frame: &'a Frame,
    /// The camera (intrinsics and pose).
    pub camera: &'a Camera,
    /// Ground truth, for an oracle only.
    pub truth: &'a Truth,
}

/// Something that turns a frame into a post-processed scene (objects with boxes, classes,
/// scores and paired grasp rectangles, "lies on" relations).
pub trait Perception: Sync {
    /// The variant's name (`oracle`, `model`, ...).
    fn name(&self) -> &str;
    /// Whether [`Truth::grasps`] must be filled (sampling them costs time).
    fn needs_truth_grasps(&self) -> bool {
        false
    }
    /// The scene seen in `obs`.
    fn perceive(&self, obs: &Observation<'_>) -> Result<Scene, String>;
}

/// Ground-truth perception: every annotated object with its visible box, class, score 1,
/// the contact graph's relations, and one kept grasp per object (antipodal before pinch,
/// then the one nearest the object's centre of mass). Measures the robot and the planner
/// alone.
#[derive(Debug, Clone, Copy, Default)]
pub struct Oracle {
    /// Jaw size of the drawn rectangles, metres.
    pub jaw_size: f32,
}

impl Perception for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }

    fn needs_truth_grasps(&self) -> bool {
        true
    }

    fn perceive(&self, obs: &Observation<'_>) -> Result<Scene, String> {
        let t = obs.truth;
        let jaw = if self.jaw_size > 0.0 {
            self.jaw_size
        } else {
            0.02
        };
        let mut index = vec![None; t.classes.len()];
        let mut objects = Vec::new();
        for (o, v) in t.visibility.iter().enumerate() {
            let (true, Some(bbox)) = (v.annotated, v.bbox) else {
                continue;
            };
            let c = t.centres[o];
            let grasp = t
                .grasps
                .iter()
                .filter(|g| g.object == o && g.verdict == mtgrasp_sim::grasp::Verdict::Ok)
                .filter_map(|g| {
                    let corners = g.image_corners(obs.camera, jaw)?;
                    let d = ((g.centre[0] - c[0]).powi(2) + (g.centre[1] - c[1]).powi(2)).sqrt();
                    Some((g.kind != GraspKind::Antipodal, d, corners))
                })
                .min_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)))
                .and_then(|(_, _, corners)| {
                    GraspRect::from_corners(&corners)
                        .ok()
                        .map(|r| SceneGrasp::from_rect(&r, 1.0, Some(t.classes[o].clone())))
                });
            index[o] = Some(objects.len());
            objects.push(SceneObject {
                bbox,
                class: t.classes[o].clone(),
                score: 1.0,
                grasp,
                children: Vec::new(),
                parents: Vec::new(),
            });
        }
        let relations = t
            .relations
            .iter()
            .filter_map(|r| {
                Some(Relation {
                    parent: index[r.parent]?,
                    child: index[r.child]?,
                    score: 1.0,
                })
            })
            .collect();
        let grasps = objects.iter().filter_map(|o| o.grasp.clone()).collect();
        Ok(Scene {
            objects,
            grasps,
            relations,
            dropped_relations: Vec::new(),
        })
    }
}

/// Whether a top-down gripper can take an object of this model, lying at `pose`, at all:
/// some horizontal extent fits the opening with clearance, it is pinched at its edge, or
/// it is a tape (grasped across its wall lying flat, across its width on its edge) or an
/// upright cup (across its wall with a finger inside; a cup on its side or upside down is
/// wider than the gripper every way and offers no wall from above).
pub fn fits_gripper(
    model: &mtgrasp_sim::library::ObjectModel,
    pose: &rapier3d::math::Pose3,
    max_opening: f32,
    clearance: f32,
) -> bool {
    if is_pinchable(model) || model.class_name() == "tape" {
        return true;
    }
    // The cup's mouth is its local +z; upright within 30 degrees.
    let upright = (pose.rotation * rapier3d::math::Vec3::Z).z > 30f32.to_radians().cos();
    if model.class_name() == "cup" && upright {
        return true;
    }
    let (lo, hi) = model.local_aabb();
    let e = hi - lo;
    e.x.min(e.y) <= max_opening - 2.0 * clearance
}

/// Runs `specs` in parallel (rayon, `threads` workers, 1 to [`mtgrasp_sim::output::MAX_THREADS`],
/// default one per CPU; each trial single-threaded, so the records do not depend on the
/// thread count), handing each record to `finished` the moment its trial ends (from the
/// worker that ran it: the caller journals it; an error stops the run); `record(spec)`
/// names the folder a trial is recorded in; with `frames`, every step's frame and labels
/// go into that VMRD-layout data set ([`export`]). Records come back in `specs` order.
pub fn run_trials(
    cfg: &BenchConfig,
    specs: &[TrialSpec],
    perception: &dyn Perception,
    threads: Option<usize>,
    record: &(dyn Fn(&TrialSpec) -> Option<std::path::PathBuf> + Sync),
    frames: Option<&std::path::Path>,
    finished: &(dyn Fn(&TrialRecord) -> Result<(), SimError> + Sync),
) -> Result<Vec<TrialRecord>, SimError> {
    use rayon::prelude::*;
    cfg.validate()?;
    let max = mtgrasp_sim::output::MAX_THREADS;
    if let Some(t) = threads
        && !(1..=max).contains(&t)
    {
        return Err(SimError::invalid(format!(
            "threads must be 1 to {max}, got {t}"
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| SimError::invalid(format!("thread pool: {e}")))?;
    pool.install(|| {
        specs
            .par_iter()
            .map(|s| {
                let dir = record(s);
                let r = run_trial(cfg, s, perception, dir.as_deref(), frames)?;
                finished(&r)?;
                Ok(r)
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> BenchConfig {
        let mut cfg = BenchConfig::new(160, 120).unwrap();
        cfg.pile.labels.min_visible_pixels = 8;
        cfg.trials = 1;
        cfg
    }

    #[test]
    fn one_tiny_trial_of_each_task_with_the_oracle() {
        let cfg = tiny();
        let oracle = Oracle { jaw_size: 0.02 };
        for (task, n) in [(Task::Cs, 3), (Task::Ss, 2), (Task::Is, 3)] {
            let spec = TrialSpec {
                id: format!("{task}-{n}-000"),
                task,
                objects: n,
                index: 0,
            };
            let a = run_trial(&cfg, &spec, &oracle, None, None).unwrap();
            // The oracle does not reach every target yet (see the README's table); the
            // loop runs, moves and records.
            assert!(a.moves >= 1 && !a.steps.is_empty(), "{a:#?}");
            assert_eq!(a.success, a.failure.is_none());
            let b = run_trial(&cfg, &spec, &oracle, None, None).unwrap();
            assert_eq!(a.steps, b.steps, "same seed, same trial");
            // Targets come from the target classes only (the flat covers are obstacles).
            assert!(
                DEFAULT_TARGET_CLASSES.contains(&a.target_class.as_str()),
                "{}",
                a.target_class
            );
        }
    }

    #[test]
    fn a_cup_fits_the_gripper_upright_only() {
        use mtgrasp_data::{VMRD_CLASSES, class_index};
        use rapier3d::glamx::Quat;
        use rapier3d::math::{Pose3, Vec3};
        let c = class_index(&VMRD_CLASSES, "cup").unwrap();
        let cup =
            mtgrasp_sim::library::generate(c, &mut mtgrasp_sim::rng::pile_rng(2, 0, 0, 0)).unwrap();
        let at = |q: Quat| Pose3::from_parts(Vec3::ZERO, q);
        let fits = |q: Quat| fits_gripper(&cup, &at(q), 0.075, 0.004);
        assert!(fits(Quat::IDENTITY));
        assert!(fits(Quat::from_rotation_x(0.3)), "leaning a little");
        assert!(
            !fits(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)),
            "on its side"
        );
        assert!(
            !fits(Quat::from_rotation_x(std::f32::consts::PI)),
            "upside down"
        );
        // A tape fits any way (its wall lying flat, its width on its edge).
        let t = class_index(&VMRD_CLASSES, "tape").unwrap();
        let tape =
            mtgrasp_sim::library::generate(t, &mut mtgrasp_sim::rng::pile_rng(2, 0, 0, 0)).unwrap();
        let side = at(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2));
        assert!(fits_gripper(&tape, &side, 0.075, 0.004));
    }

    #[test]
    fn bad_settings_are_rejected() {
        let mut cfg = tiny();
        cfg.trials = 0;
        assert!(cfg.validate().is_err());
        cfg.trials = MAX_TRIALS + 1;
        assert!(cfg.validate().is_err());
        let mut cfg = tiny();
        cfg.objects = (6, 9);
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("none of the tasks")
        );
        assert!("xs".parse::<Task>().is_err());
        assert_eq!(tiny().cells().len(), 9);
    }
}
