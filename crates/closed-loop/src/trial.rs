//! One closed-loop trial: draw the pile and the target, then perceive, plan and grasp
//! until the target is picked or a failure rule ends it (see the module doc of
//! [`super`]).

use super::{BenchConfig, Observation, Perception, Task, Truth, fits_gripper};
use crate::robot::{GraspOutcome, GripperCommand, command_from_rect, execute};
use mtgrasp_geometry::camera::GraspPose;
use mtgrasp_geometry::{BBox, GraspRect};
use mtgrasp_scene::{ConfidentView, PickPlan, Scene, Target};
use mtgrasp_sim::SimError;
use mtgrasp_sim::camera::Camera;
use mtgrasp_sim::grasp::sample_grasps;
use mtgrasp_sim::labels::{LiesOn, relations, visibility};
use mtgrasp_sim::library::ObjectModel;
use mtgrasp_sim::pile::{PileKind, PileState, generate_pile};
use mtgrasp_sim::placed::PlacedPile;
use mtgrasp_sim::render::{Frame, RenderInput, render};
use mtgrasp_sim::rng::{PixelNoise, pile_rng};
use mtgrasp_sim::shapes::PoseRecord;
use rand::RngExt;
use rapier3d::math::Pose3;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// One trial to run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrialSpec {
    /// `TASK-N-K`, e.g. `is-4-007`.
    pub id: String,
    /// The task.
    pub task: Task,
    /// Objects in the pile.
    pub objects: u32,
    /// The trial's number within its cell.
    pub index: u32,
}

/// Every trial of a run, cell by cell.
pub fn trial_specs(cfg: &BenchConfig) -> Vec<TrialSpec> {
    let mut out = Vec::new();
    for (task, n) in cfg.cells() {
        for k in 0..cfg.trials {
            out.push(TrialSpec {
                id: format!("{task}-{n}-{k:03}"),
                task,
                objects: n,
                index: k,
            });
        }
    }
    out
}

/// One step of a trial, as `trials.jsonl` records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Objects the perception returned above the score threshold.
    pub detections: usize,
    /// Their classes.
    pub classes: Vec<String>,
    /// Relations among them.
    pub relations: usize,
    /// Whether the plan found the target.
    pub target_visible: bool,
    /// Classes in pick order.
    pub plan: Vec<String>,
    /// Why the first pick is in the plan.
    pub reason: Option<String>,
    /// The world object the first pick was matched to (pile index).
    pub intended: Option<usize>,
    /// Whether something lay on the target before this move.
    pub target_covered: bool,
    /// The grasp's metric pose (camera and world frames).
    pub grasp_pose: Option<GraspPose>,
    /// The gripper command executed.
    pub command: Option<GripperCommand>,
    /// What came of the move (`no_grasp`, `no_depth`, or a grasp outcome).
    pub outcome: String,
    /// The object lifted (pile index).
    pub lifted: Option<usize>,
    /// What the fingers met (pile indices).
    pub touched: [Option<usize>; 2],
    /// Whether each finger stopped on something on the way down.
    pub blocked: [bool; 2],
    /// Largest displacement of an object left on the table, metres.
    pub displacement: f32,
}

/// One trial, a line of `trials.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// The trial.
    pub id: String,
    /// The perception variant.
    pub variant: String,
    /// The run seed.
    pub seed: u64,
    /// The task.
    pub task: Task,
    /// Objects in the pile.
    pub objects: u32,
    /// The pile index drawn (for `generate_pile`).
    pub pile_index: u64,
    /// The target's pile index and class.
    pub target: usize,
    /// The target's class.
    pub target_class: String,
    /// Classes of the pile, in pile order.
    pub classes: Vec<String>,
    /// Steps, one per perception.
    pub steps: Vec<StepRecord>,
    /// Moves made (grasp attempts, executed or not).
    pub moves: u32,
    /// Grasps executed.
    pub grasps: u32,
    /// Grasps that lifted an object.
    pub lifts: u32,
    /// Whether the trial succeeded.
    pub success: bool,
    /// Why it failed.
    pub failure: Option<String>,
    /// Wall time, seconds (not part of what the seed decides).
    pub seconds: f64,
}

/// Task salt of pile indices, so that cells draw different piles.
fn pile_base(task: Task, n: u32, index: u32) -> u64 {
    let t = match task {
        Task::Cs => 1u64,
        Task::Ss => 2,
        Task::Is => 3,
    };
    ((t * 32 + u64::from(n)) << 40) | (u64::from(index) << 10)
}

/// Objects lying on `o`, directly or through others.
fn above(rels: &[LiesOn], o: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut stack = vec![o];
    while let Some(v) = stack.pop() {
        for r in rels.iter().filter(|r| r.parent == v) {
            if !out.contains(&r.child) {
                out.push(r.child);
                stack.push(r.child);
            }
        }
    }
    out
}

/// Draws the pile and target of `spec` (redrawing bounded times).
fn draw_pile(cfg: &BenchConfig, spec: &TrialSpec) -> Result<(PileState, u64, usize), SimError> {
    let mut pc = cfg.pile.clone();
    pc.kind = match spec.task {
        Task::Cs => PileKind::Cluttered,
        Task::Ss => PileKind::Stacking,
        Task::Is => PileKind::Invisible,
    };
    pc.objects = (spec.objects, spec.objects);
    let g = &pc.grasps.gripper;
    for k in 0..256u64 {
        let index = pile_base(spec.task, spec.objects, spec.index) + k;
        let p = generate_pile(&pc, cfg.seed, index)?;
        let s = p.state;
        if !s.settled || !s.kind_satisfied || s.objects.len() != spec.objects as usize {
            continue;
        }
        let poses = s.poses()?;
        if !s
            .objects
            .iter()
            .zip(&poses)
            .all(|(o, p)| fits_gripper(&o.model, p, g.max_opening, g.clearance))
        {
            continue;
        }
        // VMRD labels grasps on every object it annotates: a pile in which an annotated
        // object has no kept grasp (a box lying tilted across others, wider than the
        // opening along every top-down closing line) is one no top-down gripper clears.
        let graspable = |i: usize| s.positive_grasps().any(|g| g.object == i);
        if !(0..s.objects.len()).all(|i| !s.objects[i].visibility.annotated || graspable(i)) {
            continue;
        }
        let unique = |t: usize| {
            s.objects
                .iter()
                .filter(|o| o.class_name == s.objects[t].class_name)
                .count()
                == 1
        };
        let candidates: Vec<usize> = match spec.task {
            Task::Cs => (0..s.objects.len())
                .filter(|&t| {
                    s.objects[t].visibility.annotated && !s.relations.iter().any(|r| r.parent == t)
                })
                .collect(),
            Task::Ss => {
                let most = (0..s.objects.len())
                    .map(|t| above(&s.relations, t).len())
                    .max()
                    .unwrap_or(0);
                (0..s.objects.len())
                    .filter(|&t| most > 0 && above(&s.relations, t).len() == most)
                    .collect()
            }
            Task::Is => s.target.into_iter().collect(),
        };
        let allowed = |t: usize| {
            cfg.target_classes.as_ref().is_none_or(|list| {
                list.iter()
                    .any(|c| c.eq_ignore_ascii_case(&s.objects[t].class_name))
            })
        };
        let candidates: Vec<usize> = candidates
            .into_iter()
            .filter(|&t| unique(t) && allowed(t))
            .collect();
        if candidates.is_empty() {
            continue;
        }
        let mut rng = pile_rng(cfg.seed, index, 0, 77);
        let t = candidates[rng.random_range(0..candidates.len())];
        return Ok((s, index, t));
    }
    Err(SimError::invalid(format!(
        "trial {}: no usable pile in 256 draws",
        spec.id
    )))
}

/// The world of a trial between moves.
struct TrialWorld {
    models: Vec<ObjectModel>,
    poses: Vec<Option<Pose3>>,
}

impl TrialWorld {
    fn present(&self) -> Vec<usize> {
        (0..self.models.len())
            .filter(|&i| self.poses[i].is_some())
            .collect()
    }
}

/// Runs one trial with `perception`. With `record`, every step's annotated picture and
/// world state are written there; with `frames`, every step's frame and exact labels go
/// into that VMRD-layout data set ([`crate::export`]). The loop's stages are those of
/// `Trial` (this module): one move is `observe`, `plan`, `act` and `judge`.
pub fn run_trial(
    cfg: &BenchConfig,
    spec: &TrialSpec,
    perception: &dyn Perception,
    record: Option<&Path>,
    frames: Option<&Path>,
) -> Result<TrialRecord, SimError> {
    let t0 = Instant::now();
    let mut trial = Trial::start(cfg, spec, perception, record, frames)?;
    let failure = loop {
        if let Next::End(failure) = trial.next_move()? {
            break failure;
        }
    };
    trial.finish(failure, t0)
}

/// What a trial's stages share, rapier's pipeline style: the settings, the pile and its
/// world between moves, the record so far and the loop's counters. Each stage is a
/// function of this state and of what the stage before returned.
struct Trial<'a> {
    cfg: &'a BenchConfig,
    spec: &'a TrialSpec,
    perception: &'a dyn Perception,
    record: Option<&'a Path>,
    /// The data set every step's frame is exported to, if any.
    frames: Option<&'a Path>,
    /// The pile drawn (its camera, light, table and sensor stay for the whole trial).
    state: PileState,
    camera: Camera,
    world: TrialWorld,
    pile_index: u64,
    /// The target's pile index and class.
    target: usize,
    target_class: String,
    rec: TrialRecord,
    fails_in_a_row: u32,
    /// The target's box the last time it was seen (the invisible-target rule uses it).
    last_seen: Option<BBox>,
    step_no: u32,
}

/// Whether a trial goes on after a move.
#[derive(Debug, PartialEq)]
enum Next {
    /// Another move.
    Move,
    /// The trial ends: `None` a success, else why it failed.
    End(Option<String>),
}

/// One frame of the objects still on the table ([`Trial::observe`]).
struct Seen {
    /// Pile indices of the objects on the table; the others are in that order.
    present: Vec<usize>,
    models: Vec<ObjectModel>,
    poses: Vec<Pose3>,
    frame: Frame,
    truth: Truth,
    /// Whether something lies on the target (the world's contact graph).
    target_covered: bool,
}

/// What a move did ([`Trial::act`]).
enum Move {
    /// The plan was empty.
    NothingToPick,
    /// The first pick had no grasp, or no depth under its grasp: nothing executed.
    NotExecuted,
    /// A grasp was executed.
    Executed {
        /// The object the pick was meant for (pile index).
        intended: Option<usize>,
        /// The object lifted (pile index).
        lifted: Option<usize>,
        outcome: GraspOutcome,
    },
}

impl<'a> Trial<'a> {
    /// Draws the pile and the target of `spec` and starts the record.
    fn start(
        cfg: &'a BenchConfig,
        spec: &'a TrialSpec,
        perception: &'a dyn Perception,
        record: Option<&'a Path>,
        frames: Option<&'a Path>,
    ) -> Result<Self, SimError> {
        let (state, pile_index, target) = draw_pile(cfg, spec)?;
        let camera: Camera = state.camera()?;
        let world = TrialWorld {
            models: state.models(),
            poses: state.poses()?.into_iter().map(Some).collect(),
        };
        let target_class = state.objects[target].class_name.clone();
        let rec = TrialRecord {
            id: spec.id.clone(),
            variant: perception.name().to_string(),
            seed: cfg.seed,
            task: spec.task,
            objects: spec.objects,
            pile_index,
            target,
            target_class: target_class.clone(),
            classes: state.objects.iter().map(|o| o.class_name.clone()).collect(),
            steps: Vec::new(),
            moves: 0,
            grasps: 0,
            lifts: 0,
            success: false,
            failure: None,
            seconds: 0.0,
        };
        if let Some(dir) = record {
            std::fs::create_dir_all(dir)
                .map_err(|e| SimError::invalid(format!("{}: {e}", dir.display())))?;
        }
        Ok(Self {
            cfg,
            spec,
            perception,
            record,
            frames,
            state,
            camera,
            world,
            pile_index,
            target,
            target_class,
            rec,
            fails_in_a_row: 0,
            last_seen: None,
            step_no: 0,
        })
    }

    /// One move: [`Trial::observe`], [`Trial::plan`], [`Trial::act`], [`Trial::judge`];
    /// the motion budget and the target leaving the table end the trial first.
    fn next_move(&mut self) -> Result<Next, SimError> {
        if self.rec.moves >= self.cfg.max_moves {
            let why = format!("motion budget of {} moves spent", self.cfg.max_moves);
            return Ok(Next::End(Some(why)));
        }
        let Some(seen) = self.observe()? else {
            return Ok(Next::End(Some("the target left the table".into())));
        };
        let (confident, plan, mut step) = self.plan(&seen)?;
        let done = self.act(&seen, &confident, &plan, &mut step)?;
        Ok(self.judge(step, done, seen.target_covered))
    }

    /// Renders the objects still on the table and what is true of them; `None` when the
    /// target is no longer among them.
    fn observe(&self) -> Result<Option<Seen>, SimError> {
        let present = self.world.present();
        let Some(t_local) = present.iter().position(|&i| i == self.target) else {
            return Ok(None);
        };
        let w = &self.world;
        let models: Vec<ObjectModel> = present.iter().map(|&i| w.models[i].clone()).collect();
        let poses: Vec<Pose3> = present.iter().filter_map(|&i| w.poses[i]).collect();
        let placed = PlacedPile::new(&models, &poses)?;
        let (seed, pile, step) = (self.cfg.seed, self.pile_index, self.step_no);
        let input = RenderInput {
            camera: &self.camera,
            lighting: &self.state.lighting,
            table: &self.state.table,
            sensor: &self.state.sensor,
            rgb_noise: PixelNoise::new(seed, pile, 1000 + 2 * step, 1),
            depth_noise: PixelNoise::new(seed, pile, 1001 + 2 * step, 2),
        };
        let frame = render(&placed, &input);
        let truth = truth_of(
            self.cfg,
            &placed,
            &frame,
            &self.camera,
            self.perception.needs_truth_grasps() || self.frames.is_some(),
            pile,
            step,
        );
        let target_covered = !above(&truth.relations, t_local).is_empty();
        Ok(Some(Seen {
            present,
            models,
            poses,
            frame,
            truth,
            target_covered,
        }))
    }

    /// Perceives `seen`'s frame, plans the picks that reach the target and starts the
    /// move's record (written, with the frame, for a recorded trial). Returns the
    /// confident part of the scene (what the plan's indices refer to), the plan and the
    /// step record.
    fn plan(&mut self, seen: &Seen) -> Result<(Scene, PickPlan, StepRecord), SimError> {
        let obs = Observation {
            frame: &seen.frame,
            camera: &self.camera,
            truth: &seen.truth,
        };
        let name = self.perception.name();
        let scene = self
            .perception
            .perceive(&obs)
            .map_err(|e| SimError::invalid(format!("perception {name}: {e}")))?;
        let grasp_gate = self.cfg.grasp_min_score.unwrap_or(self.cfg.min_score);
        let view = ConfidentView::with_gates(&scene, self.cfg.min_score, grasp_gate)
            .map_err(|e| SimError::invalid(e.to_string()))?;
        let target = Target::Class(self.target_class.clone());
        let plan = view
            .plan(&self.spec.id, &target, self.last_seen.as_ref())
            .map_err(|e| SimError::invalid(e.to_string()))?;
        let step = StepRecord {
            detections: view.scene.objects.len(),
            classes: view.scene.objects.iter().map(|o| o.class.clone()).collect(),
            relations: view.scene.relations.len(),
            target_visible: plan.target_visible,
            plan: plan.steps.iter().map(|s| s.class.clone()).collect(),
            reason: plan.steps.first().map(|s| s.reason.describe().to_string()),
            intended: None,
            target_covered: seen.target_covered,
            grasp_pose: None,
            command: None,
            outcome: String::new(),
            lifted: None,
            touched: [None; 2],
            blocked: [false; 2],
            displacement: 0.0,
        };
        if let Some(t) = plan.target_object {
            self.last_seen = Some(view.scene.objects[t].bbox);
        }
        if let Some(root) = self.frames {
            let id = crate::export::frame_id(&self.spec.id, self.perception.name(), self.step_no);
            crate::export::write_step_frame(
                root,
                &crate::export::StepFrame {
                    id,
                    frame: &seen.frame,
                    truth: &seen.truth,
                    models: &seen.models,
                    present: &seen.present,
                    camera: &self.camera,
                    jaw_size: self.cfg.gripper().jaw_size,
                },
            )?;
        }
        if let Some(dir) = self.record {
            let (frame, present) = (&seen.frame, &seen.present);
            write_step(
                dir,
                self.step_no,
                frame,
                &view.scene,
                &plan,
                present,
                &self.world,
            )?;
        }
        self.step_no += 1;
        Ok((view.scene, plan, step))
    }

    /// Acts on the plan's first pick: matches it to a world object, turns its grasp into a
    /// gripper command and executes it in physics, recording each in `step`; the world
    /// takes the poses the pile settled in.
    fn act(
        &mut self,
        seen: &Seen,
        confident: &Scene,
        plan: &PickPlan,
        step: &mut StepRecord,
    ) -> Result<Move, SimError> {
        let cfg = self.cfg;
        let Some(first) = plan.steps.first() else {
            step.outcome = "nothing_to_pick".into();
            return Ok(Move::NothingToPick);
        };
        let det_box = confident.objects[first.object].bbox;
        let intended = match_object(&seen.truth, &det_box).map(|l| seen.present[l]);
        step.intended = intended;
        self.rec.moves += 1;
        let rect = first.grasp.and_then(|c| {
            GraspRect::from_corners(&c.map(|p| mtgrasp_geometry::Point::new(p[0], p[1]))).ok()
        });
        let Some(rect) = rect else {
            step.outcome = "no_grasp".into();
            return Ok(Move::NotExecuted);
        };
        let depth = &seen.frame.sensor_depth;
        let (gripper, robot) = (cfg.gripper(), &cfg.robot);
        let Ok((cmd, pose)) = command_from_rect(&rect, depth, &self.camera, gripper, robot) else {
            step.outcome = "no_depth".into();
            return Ok(Move::NotExecuted);
        };
        step.grasp_pose = Some(pose);
        step.command = Some(cmd);
        self.rec.grasps += 1;
        let physics = &cfg.pile.physics;
        let e = execute(&seen.models, &seen.poses, &cmd, gripper, robot, physics)?;
        step.outcome = match e.outcome {
            GraspOutcome::Lifted => "lifted",
            GraspOutcome::ClosedOnAir => "closed_on_air",
            GraspOutcome::OneFinger => "one_finger",
            GraspOutcome::TwoObjects => "two_objects",
            GraspOutcome::NotAntipodal => "not_antipodal",
            GraspOutcome::Slipped => "slipped",
        }
        .into();
        step.touched = e.touched.map(|t| t.map(|l| seen.present[l]));
        step.displacement = e.max_displacement;
        step.blocked = e.blocked;
        let lifted = e.lifted.map(|l| seen.present[l]);
        step.lifted = lifted;
        for (l, p) in e.poses.iter().enumerate() {
            self.world.poses[seen.present[l]] = *p;
        }
        Ok(Move::Executed {
            intended,
            lifted,
            outcome: e.outcome,
        })
    }

    /// The trial's rules after a move (the crate doc): records `step` and says whether the
    /// trial goes on. `covered`: whether something lay on the target before the move.
    fn judge(&mut self, step: StepRecord, done: Move, covered: bool) -> Next {
        self.rec.steps.push(step);
        let max = self.cfg.max_failures_in_a_row;
        let in_a_row = |n: u32| Next::End(Some(format!("{n} failed grasps in a row")));
        let cs = self.spec.task == Task::Cs;
        match done {
            Move::NothingToPick => Next::End(Some("the plan is empty".into())),
            Move::NotExecuted => {
                self.fails_in_a_row += 1;
                if self.fails_in_a_row >= max {
                    return in_a_row(self.fails_in_a_row);
                }
                Next::Move
            }
            Move::Executed {
                intended,
                lifted: Some(o),
                ..
            } => {
                self.rec.lifts += 1;
                self.fails_in_a_row = 0;
                if Some(o) != intended {
                    return Next::End(Some(format!(
                        "lifted {} (object {o}), which it did not mean to",
                        self.world.models[o].class_name()
                    )));
                }
                if o != self.target {
                    return Next::Move;
                }
                if covered {
                    return Next::End(Some("grasped the target while something lay on it".into()));
                }
                let tries = self.rec.steps.iter();
                if cs && tries.filter(|s| s.intended == Some(self.target)).count() > 1 {
                    return Next::End(Some("the target was not picked on the first try".into()));
                }
                Next::End(None)
            }
            Move::Executed {
                intended,
                lifted: None,
                outcome,
            } => {
                self.fails_in_a_row += 1;
                if cs && intended == Some(self.target) {
                    return Next::End(Some(format!(
                        "the first grasp of the target failed ({})",
                        outcome.describe()
                    )));
                }
                if self.fails_in_a_row >= max {
                    return in_a_row(self.fails_in_a_row);
                }
                Next::Move
            }
        }
    }

    /// The record, with the outcome and the wall time since `t0` (written as `trial.json`
    /// for a recorded trial).
    fn finish(mut self, failure: Option<String>, t0: Instant) -> Result<TrialRecord, SimError> {
        self.rec.success = failure.is_none();
        self.rec.failure = failure;
        self.rec.seconds = t0.elapsed().as_secs_f64();
        if let Some(dir) = self.record {
            let text = serde_json::to_string_pretty(&self.rec)
                .map_err(|e| SimError::invalid(e.to_string()))?;
            std::fs::write(dir.join("trial.json"), text)
                .map_err(|e| SimError::invalid(format!("{}: {e}", dir.display())))?;
        }
        Ok(self.rec)
    }
}

/// The ground truth of the current frame.
fn truth_of(
    cfg: &BenchConfig,
    placed: &PlacedPile,
    frame: &Frame,
    camera: &Camera,
    with_grasps: bool,
    pile_index: u64,
    step: u32,
) -> Truth {
    let vis = visibility(frame, &cfg.pile.labels);
    let rels = relations(placed, &cfg.pile.labels);
    // Their own random stream: sampling them (for an export) changes nothing else.
    let grasps = if with_grasps {
        let annotated: Vec<bool> = vis.iter().map(|v| v.annotated).collect();
        let mut rng = pile_rng(cfg.seed, pile_index, 1000 + step, 3);
        sample_grasps(
            placed,
            frame,
            camera,
            &annotated,
            &cfg.pile.grasps,
            &mut rng,
        )
    } else {
        Vec::new()
    };
    Truth {
        classes: placed
            .models
            .iter()
            .map(|m| m.class_name().to_string())
            .collect(),
        visibility: vis,
        relations: rels,
        grasps,
        centres: (0..placed.models.len())
            .map(|o| placed.object_centre(o).to_array())
            .collect(),
    }
}

/// The object (index among those on the table) whose visible box overlaps `b` best
/// (IoU above 0.3).
fn match_object(truth: &Truth, b: &BBox) -> Option<usize> {
    truth
        .visibility
        .iter()
        .enumerate()
        .filter_map(|(i, v)| Some((i, v.bbox?.iou(b))))
        .filter(|&(_, iou)| iou > 0.3)
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i)
}

/// Writes step `k`'s annotated picture and world state into `dir`.
fn write_step(
    dir: &Path,
    k: u32,
    frame: &Frame,
    scene: &Scene,
    plan: &PickPlan,
    present: &[usize],
    world: &TrialWorld,
) -> Result<(), SimError> {
    let io = |e: std::io::Error| SimError::invalid(format!("{}: {e}", dir.display()));
    let mut img = image::RgbImage::from_raw(frame.width, frame.height, frame.rgb.clone())
        .ok_or_else(|| SimError::invalid("frame size"))?;
    mtgrasp_scene::draw::draw_scene(&mut img, scene, Some(plan), &Default::default());
    let png = mtgrasp_scene::draw::encode_png(&img).map_err(|e| SimError::Encode {
        what: format!("step {k}"),
        message: e.to_string(),
    })?;
    std::fs::write(dir.join(format!("step-{k:02}.png")), png).map_err(io)?;
    #[derive(Serialize)]
    struct WorldObject<'a> {
        object: usize,
        class: &'a str,
        pose: PoseRecord,
    }
    let objects: Vec<WorldObject> = present
        .iter()
        .filter_map(|&i| {
            Some(WorldObject {
                object: i,
                class: world.models[i].class_name(),
                pose: PoseRecord::from_pose(&world.poses[i]?),
            })
        })
        .collect();
    let text =
        serde_json::to_string_pretty(&objects).map_err(|e| SimError::invalid(e.to_string()))?;
    std::fs::write(dir.join(format!("step-{k:02}.world.json")), text).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Oracle;

    fn tiny() -> BenchConfig {
        let mut cfg = BenchConfig::new(160, 120).unwrap();
        cfg.pile.labels.min_visible_pixels = 8;
        cfg
    }

    fn cs_spec() -> TrialSpec {
        TrialSpec {
            id: "cs-3-000".into(),
            task: Task::Cs,
            objects: 3,
            index: 0,
        }
    }

    #[test]
    fn the_stages_alone_observe_plan_and_act_once() {
        let (cfg, spec, oracle) = (tiny(), cs_spec(), Oracle { jaw_size: 0.02 });
        let mut trial = Trial::start(&cfg, &spec, &oracle, None, None).unwrap();
        // Observe: the whole pile, a frame of the camera's size, the CS target uncovered.
        let seen = trial.observe().unwrap().unwrap();
        assert_eq!(seen.present, vec![0, 1, 2]);
        assert_eq!((seen.frame.width, seen.frame.height), (160, 120));
        assert!(!seen.target_covered);
        // Plan: the oracle sees the target; nothing is done yet.
        let (confident, plan, mut step) = trial.plan(&seen).unwrap();
        assert!(plan.target_visible && !plan.steps.is_empty());
        assert!(step.outcome.is_empty() && step.command.is_none());
        assert_eq!((trial.step_no, trial.rec.moves), (1, 0));
        // Act: one move, in the step record.
        trial.act(&seen, &confident, &plan, &mut step).unwrap();
        assert_eq!(trial.rec.moves, 1);
        assert!(!step.outcome.is_empty(), "{step:?}");
        assert!(trial.rec.steps.is_empty(), "judge records the step");
    }

    #[test]
    fn the_judge_stage_alone_applies_the_rules() {
        let (cfg, spec, oracle) = (tiny(), cs_spec(), Oracle { jaw_size: 0.02 });
        let mut trial = Trial::start(&cfg, &spec, &oracle, None, None).unwrap();
        let seen = trial.observe().unwrap().unwrap();
        let (_, _, step) = trial.plan(&seen).unwrap();
        let (target, other) = (trial.target, (trial.target + 1) % 3);
        let mut judge = |done: Move, covered: bool| trial.judge(step.clone(), done, covered);
        let end = |why: &str| Next::End(Some(why.to_string()));
        assert_eq!(judge(Move::NothingToPick, false), end("the plan is empty"));
        let lift = |intended: usize, lifted: usize| Move::Executed {
            intended: Some(intended),
            lifted: Some(lifted),
            outcome: GraspOutcome::Lifted,
        };
        assert_eq!(judge(lift(other, other), false), Next::Move);
        assert!(matches!(
            judge(lift(target, other), false),
            Next::End(Some(why)) if why.ends_with("which it did not mean to")
        ));
        assert_eq!(
            judge(lift(target, target), true),
            end("grasped the target while something lay on it")
        );
        let failed = Move::Executed {
            intended: Some(target),
            lifted: None,
            outcome: GraspOutcome::Slipped,
        };
        assert_eq!(
            judge(failed, false),
            end("the first grasp of the target failed (slipped)")
        );
        assert_eq!(
            judge(Move::NotExecuted, false),
            end("2 failed grasps in a row")
        );
        assert_eq!(trial.rec.steps.len(), 6);
    }
}
