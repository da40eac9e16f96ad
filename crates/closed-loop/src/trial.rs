//! One closed-loop trial: draw the pile and the target, then perceive, plan and grasp
//! until the target is picked or a failure rule ends it (see the module doc of
//! [`super`]).

use super::{BenchConfig, Observation, Perception, Task, Truth, fits_gripper};
use crate::robot::{GraspOutcome, GripperCommand, command_from_rect, execute};
use mtgrasp_geometry::camera::GraspPose;
use mtgrasp_geometry::{BBox, GraspRect};
use mtgrasp_scene::{ConfidentView, Scene, Target};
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
/// world state are written there.
pub fn run_trial(
    cfg: &BenchConfig,
    spec: &TrialSpec,
    perception: &dyn Perception,
    record: Option<&Path>,
) -> Result<TrialRecord, SimError> {
    let t0 = Instant::now();
    let (state, pile_index, target) = draw_pile(cfg, spec)?;
    let camera: Camera = state.camera()?;
    let mut world = TrialWorld {
        models: state.models(),
        poses: state.poses()?.into_iter().map(Some).collect(),
    };
    let target_class = state.objects[target].class_name.clone();
    let mut rec = TrialRecord {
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
    let mut fails_in_a_row = 0u32;
    let mut last_seen: Option<BBox> = None;
    let mut step_no = 0u32;
    let failure: Option<String> = loop {
        if rec.moves >= cfg.max_moves {
            break Some(format!("motion budget of {} moves spent", cfg.max_moves));
        }
        let present = world.present();
        let Some(t_local) = present.iter().position(|&i| i == target) else {
            break Some("the target left the table".into());
        };
        let models: Vec<ObjectModel> = present.iter().map(|&i| world.models[i].clone()).collect();
        let poses: Vec<Pose3> = present.iter().filter_map(|&i| world.poses[i]).collect();
        let placed = PlacedPile::new(&models, &poses)?;
        let input = RenderInput {
            camera: &camera,
            lighting: &state.lighting,
            table: &state.table,
            sensor: &state.sensor,
            rgb_noise: PixelNoise::new(cfg.seed, pile_index, 1000 + 2 * step_no, 1),
            depth_noise: PixelNoise::new(cfg.seed, pile_index, 1001 + 2 * step_no, 2),
        };
        let frame = render(&placed, &input);
        let truth = truth_of(
            cfg, &placed, &frame, &camera, perception, pile_index, step_no,
        );
        let obs = Observation {
            frame: &frame,
            camera: &camera,
            truth: &truth,
        };
        let scene = perception
            .perceive(&obs)
            .map_err(|e| SimError::invalid(format!("perception {}: {e}", perception.name())))?;
        let view = ConfidentView::new(&scene, cfg.min_score)
            .map_err(|e| SimError::invalid(e.to_string()))?;
        let plan = view
            .plan(
                &spec.id,
                &Target::Class(target_class.clone()),
                last_seen.as_ref(),
            )
            .map_err(|e| SimError::invalid(e.to_string()))?;
        let covered = !above(&truth.relations, t_local).is_empty();
        let mut step = StepRecord {
            detections: view.scene.objects.len(),
            classes: view.scene.objects.iter().map(|o| o.class.clone()).collect(),
            relations: view.scene.relations.len(),
            target_visible: plan.target_visible,
            plan: plan.steps.iter().map(|s| s.class.clone()).collect(),
            reason: plan.steps.first().map(|s| s.reason.describe().to_string()),
            intended: None,
            target_covered: covered,
            grasp_pose: None,
            command: None,
            outcome: String::new(),
            lifted: None,
            touched: [None; 2],
            blocked: [false; 2],
            displacement: 0.0,
        };
        if let Some(t) = plan.target_object {
            last_seen = Some(view.scene.objects[t].bbox);
        }
        if let Some(dir) = record {
            write_step(dir, step_no, &frame, &view.scene, &plan, &present, &world)?;
        }
        step_no += 1;
        let Some(first) = plan.steps.first() else {
            step.outcome = "nothing_to_pick".into();
            rec.steps.push(step);
            break Some("the plan is empty".into());
        };
        let det_box = view.scene.objects[first.object].bbox;
        let intended = match_object(&truth, &det_box).map(|l| present[l]);
        step.intended = intended;
        rec.moves += 1;
        let rect = first.grasp.and_then(|c| {
            GraspRect::from_corners(&c.map(|p| mtgrasp_geometry::Point::new(p[0], p[1]))).ok()
        });
        let Some(rect) = rect else {
            step.outcome = "no_grasp".into();
            rec.steps.push(step);
            fails_in_a_row += 1;
            if fails_in_a_row >= cfg.max_failures_in_a_row {
                break Some(format!("{fails_in_a_row} failed grasps in a row"));
            }
            continue;
        };
        let cmd = match command_from_rect(
            &rect,
            &frame.sensor_depth,
            &camera,
            cfg.gripper(),
            &cfg.robot,
        ) {
            Ok(c) => c,
            Err(_) => {
                step.outcome = "no_depth".into();
                rec.steps.push(step);
                fails_in_a_row += 1;
                if fails_in_a_row >= cfg.max_failures_in_a_row {
                    break Some(format!("{fails_in_a_row} failed grasps in a row"));
                }
                continue;
            }
        };
        step.grasp_pose = Some(cmd.1);
        step.command = Some(cmd.0);
        rec.grasps += 1;
        let e = execute(
            &models,
            &poses,
            &cmd.0,
            cfg.gripper(),
            &cfg.robot,
            &cfg.pile.physics,
        )?;
        step.outcome = match e.outcome {
            GraspOutcome::Lifted => "lifted",
            GraspOutcome::ClosedOnAir => "closed_on_air",
            GraspOutcome::OneFinger => "one_finger",
            GraspOutcome::TwoObjects => "two_objects",
            GraspOutcome::NotAntipodal => "not_antipodal",
            GraspOutcome::Slipped => "slipped",
        }
        .into();
        step.touched = e.touched.map(|t| t.map(|l| present[l]));
        step.displacement = e.max_displacement;
        step.blocked = e.blocked;
        let lifted = e.lifted.map(|l| present[l]);
        step.lifted = lifted;
        for (l, p) in e.poses.iter().enumerate() {
            world.poses[present[l]] = *p;
        }
        rec.steps.push(step);
        match lifted {
            Some(o) => {
                rec.lifts += 1;
                fails_in_a_row = 0;
                if Some(o) != intended {
                    break Some(format!(
                        "lifted {} (object {o}), which it did not mean to",
                        world.models[o].class_name()
                    ));
                }
                if o == target {
                    if covered {
                        break Some("grasped the target while something lay on it".into());
                    }
                    if spec.task == Task::Cs
                        && rec
                            .steps
                            .iter()
                            .filter(|s| s.intended == Some(target))
                            .count()
                            > 1
                    {
                        break Some("the target was not picked on the first try".into());
                    }
                    break None;
                }
            }
            None => {
                fails_in_a_row += 1;
                if spec.task == Task::Cs && intended == Some(target) {
                    break Some(format!(
                        "the first grasp of the target failed ({})",
                        e.outcome.describe()
                    ));
                }
                if fails_in_a_row >= cfg.max_failures_in_a_row {
                    break Some(format!("{fails_in_a_row} failed grasps in a row"));
                }
            }
        }
    };
    rec.success = failure.is_none();
    rec.failure = failure;
    rec.seconds = t0.elapsed().as_secs_f64();
    if let Some(dir) = record {
        let text =
            serde_json::to_string_pretty(&rec).map_err(|e| SimError::invalid(e.to_string()))?;
        std::fs::write(dir.join("trial.json"), text)
            .map_err(|e| SimError::invalid(format!("{}: {e}", dir.display())))?;
    }
    Ok(rec)
}

/// The ground truth of the current frame.
fn truth_of(
    cfg: &BenchConfig,
    placed: &PlacedPile,
    frame: &Frame,
    camera: &Camera,
    perception: &dyn Perception,
    pile_index: u64,
    step: u32,
) -> Truth {
    let vis = visibility(frame, &cfg.pile.labels);
    let rels = relations(placed, &cfg.pile.labels);
    let grasps = if perception.needs_truth_grasps() {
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
    plan: &mtgrasp_scene::PickPlan,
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
