//! One grasp in physics.
//!
//! The two fingers are kinematic rapier bodies (boxes of the gripper's `finger_thickness`
//! x `jaw_size` x `finger_length`) in the pile's world; the objects are the pile's dynamic bodies, so
//! whatever the fingers do pushes, drags or topples them. The grasp runs in four phases:
//!
//! 1. **Descent**: both fingers start open (`opening` apart) above the highest object and
//!    move along the approach axis towards the commanded tip position, `move_step` per
//!    physics step. Each finger stops where it would touch something (within
//!    `touch_distance`, parry contact queries before each move): a guarded, force-sensing
//!    descent, so a finger that lands on an object stays on it (and is reported
//!    `blocked`).
//! 2. **Closing**: each finger moves inward along the closing axis, `close_step` per step,
//!    until its pad face meets an object (a contact whose normal is within 45 deg of the
//!    closing direction) or the fingers meet (closed on air). A finger resting on an
//!    object's top slides over it and keeps touching it (lowered or raised with the
//!    surface, as a compliant finger pressing on a tilted sheet).
//! 3. **Grip**: both pads pressing on the same object with pushes inside the friction
//!    cone (`atan` of the smaller of pad and object friction) about the closing axis hold
//!    it (antipodal; a pad's push is the resultant of its face contacts with the object,
//!    see [`pad_push`]); so does a pad pressing on a sheet's edge while the other
//!    rests on its top ([`mtgrasp_sim::grasp::is_pinchable`]: a real sheet bends into the
//!    fingers, which rigid bodies cannot). The hold also needs the grip's friction,
//!    `2 mu grip_force_n`, to carry the object's weight, else it slips. Rigid bodies
//!    cannot squeeze, so a held object is carried by the fingers (made kinematic and moved
//!    with them), which is the documented simplification: what the grip rule decides is
//!    whether it is held, physics decides what happens to everything else.
//! 4. **Lift**: the fingers (and the held object) rise `lift` straight up, then hold still
//!    for `hold_steps`; objects lying on the held one ride along or fall. The held object
//!    is then removed, the fingers too, and the pile settles again.
//!
//! Each phase is a stage over one state (`Grasp`, in rapier's pipeline style):
//! `Grasp::new` puts the fingers above the pile, then `descend`, `close`, `grip`, `lift`
//! and `settle`, each a function of that state and of what the stage before returned.

use super::{Execution, GraspOutcome, GripperCommand, RobotConfig};
use mtgrasp_sim::SimError;
use mtgrasp_sim::grasp::GripperConfig;
use mtgrasp_sim::grasp::is_pinchable;
use mtgrasp_sim::library::ObjectModel;
use mtgrasp_sim::world::{PhysicsConfig, PileWorld};
use rapier3d::glamx::Quat;
use rapier3d::math::{Mat3, Pose3, Vec3};
use rapier3d::parry::query::{self, Contact};
use rapier3d::parry::shape::Cuboid;
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, RigidBodyBuilder, RigidBodyHandle, RigidBodyType,
};

/// A face contact stops a closing finger when its normal is within this of the closing
/// direction (cos 45 deg).
const FACE_COS: f32 = std::f32::consts::FRAC_1_SQRT_2;

struct Fingers {
    start: Vec3,
    x: Vec3,
    z: Vec3,
    rot: Quat,
    half_open: f32,

    thickness: f32,
    length: f32,
    bodies: [RigidBodyHandle; 2],
    down: [f32; 2],
    inward: [f32; 2],
    raise: f32,
}

impl Fingers {
    /// Side of finger `i` along the closing axis: `-1` or `+1`.
    fn side(i: usize) -> f32 {
        if i == 0 { -1.0 } else { 1.0 }
    }

    fn pose(&self, i: usize, down: f32, inward: f32) -> Pose3 {
        let s = Self::side(i);
        let tip = self.start + self.z * down + self.x * (s * (self.half_open - inward));
        let centre = tip + self.x * (s * 0.5 * self.thickness) - self.z * (0.5 * self.length)
            + Vec3::Z * self.raise;
        Pose3::from_parts(centre, self.rot)
    }

    fn current(&self, i: usize) -> Pose3 {
        self.pose(i, self.down[i], self.inward[i])
    }

    /// The direction finger `i` closes in.
    fn inward_dir(&self, i: usize) -> Vec3 {
        self.x * -Self::side(i)
    }
}

/// The object colliders of a world, with their object index.
fn object_colliders(world: &PileWorld) -> Vec<(ColliderHandle, usize)> {
    let mut out = Vec::new();
    for i in 0..world.len() {
        if let Some(b) = world.physics().bodies.get(world.body(i)) {
            out.extend(b.colliders().iter().map(|&c| (c, i)));
        }
    }
    out
}

/// Contacts of a finger at `pose` with every object closer than `prediction`.
fn contacts(
    world: &PileWorld,
    colliders: &[(ColliderHandle, usize)],
    pose: &Pose3,
    shape: &Cuboid,
    prediction: f32,
) -> Vec<(usize, Contact)> {
    let r = shape.half_extents.length() + prediction;
    let c = pose.translation;
    let mut out = Vec::new();
    for &(h, i) in colliders {
        let Some(col) = world.physics().colliders.get(h) else {
            continue;
        };
        let aabb = col.compute_aabb();
        if c.cmplt(aabb.mins - Vec3::splat(r)).any() || c.cmpgt(aabb.maxs + Vec3::splat(r)).any() {
            continue;
        }
        // parry's box-box contact reports a pair once its separating-axis bound is within
        // `prediction`, which for boxes meeting corner to corner can be millimetres short
        // of their distance, and its `dist` is itself approximate: only the pairs that
        // parry's exact distance query puts that close count.
        if let Ok(Some(k)) = query::contact(pose, shape, col.position(), col.shape(), prediction)
            && query::distance(pose, shape, col.position(), col.shape())
                .is_ok_and(|d| d.distance <= prediction)
        {
            out.push((i, k));
        }
    }
    out
}

/// How squarely a pad at `pose` pushes object `o` along `inward`: the cosine between
/// `inward` and the resultant of the pad's face contacts with `o` (every part of it within
/// [`PAD_BAND`], normals summed). A flat pad pressed into a concave wall (the inside of a
/// cup or a tape, rings of flat segments) can meet it at two segments, each contact
/// tilted away from the closing axis, and their sum pushes straight: the wall is wedged
/// between the pads. A single tilted contact keeps its tilt.
fn pad_push(
    world: &PileWorld,
    colliders: &[(ColliderHandle, usize)],
    pose: &Pose3,
    shape: &Cuboid,
    o: usize,
    inward: Vec3,
) -> f32 {
    let sum: Vec3 = contacts(world, colliders, pose, shape, PAD_BAND)
        .into_iter()
        .filter(|(k, c)| *k == o && c.normal1.dot(inward) >= FACE_COS)
        .map(|(_, c)| c.normal1)
        .sum();
    sum.normalize_or_zero().dot(inward)
}

/// Contacts this close (metres) to a stopped pad share its push (the pad and the object
/// give a little; the labeller's contact band is 1.5 mm).
const PAD_BAND: f32 = 0.001;

/// The depth of finger `i` (resting on a top, see [`execute`]'s closing) after it moved
/// inward: it keeps touching the surface under it, lowered while nothing is within
/// `touch_distance` and raised out of a surface that rises under it, `move_step` at a
/// time, never past `travel` (its commanded depth) and at most 50 steps either way. A
/// compliant finger pressing down on a tilted sheet does the same.
fn follow_surface(
    world: &PileWorld,
    colliders: &[(ColliderHandle, usize)],
    f: &Fingers,
    i: usize,
    shape: &Cuboid,
    robot: &RobotConfig,
    travel: f32,
) -> f32 {
    let touching = |down: f32| {
        let pose = f.pose(i, down, f.inward[i]);
        let cs = contacts(world, colliders, &pose, shape, robot.touch_distance);
        (!cs.is_empty(), cs.iter().any(|(_, c)| c.dist < 0.0))
    };
    let mut down = f.down[i];
    let (touch, inside) = touching(down);
    if inside {
        for _ in 0..50 {
            down -= robot.move_step;
            if !touching(down).1 {
                break;
            }
        }
    } else if !touch {
        for _ in 0..50 {
            let next = (down + robot.move_step).min(travel);
            if next <= down || touching(next).0 {
                break;
            }
            down = next;
        }
    }
    down
}

/// What one grasp's stages share, rapier's pipeline style: the pile's world with the two
/// fingers in it, the settings, and the physics steps taken. [`execute`] runs the stages
/// in order ([`Grasp::new`], [`Grasp::descend`], [`Grasp::close`], [`Grasp::grip`],
/// [`Grasp::lift`], [`Grasp::settle`]); each is a function of this state and what the
/// stage before returned, readable and testable alone.
struct Grasp<'a> {
    models: &'a [ObjectModel],
    robot: &'a RobotConfig,
    world: PileWorld,
    colliders: Vec<(ColliderHandle, usize)>,
    /// A finger's box.
    shape: Cuboid,
    fingers: Fingers,
    /// How far the fingertips go down along the approach, from their start to the
    /// commanded tip position.
    travel: f32,
    steps: u32,
}

impl<'a> Grasp<'a> {
    /// The pile `models` at `poses` in a world of its own, and the two fingers of `gripper`
    /// open `cmd.opening` apart (at most the gripper's) above the highest object, on the
    /// command's approach axis.
    fn new(
        models: &'a [ObjectModel],
        poses: &[Pose3],
        cmd: &GripperCommand,
        gripper: &GripperConfig,
        robot: &'a RobotConfig,
        physics: &PhysicsConfig,
    ) -> Result<Self, SimError> {
        let phys = PhysicsConfig {
            dt: robot.dt,
            max_steps: physics.max_steps.saturating_mul(2),
            ..physics.clone()
        };
        let mut world = PileWorld::new(models, poses, &phys)?;
        let colliders = object_colliders(&world);
        let top = colliders
            .iter()
            .filter_map(|&(h, _)| world.physics().colliders.get(h))
            .map(|c| c.compute_aabb().maxs.z)
            .fold(0.0f32, f32::max);

        let p = Vec3::from_array(cmd.position);
        let x = Vec3::from_array(cmd.closing).normalize();
        let z = Vec3::from_array(cmd.approach).normalize();
        let y = z.cross(x);
        let rot = Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize();
        let start_z = (top + robot.approach_clearance).max(p.z + 0.005);
        let travel = (start_z - p.z) / -z.z;
        let opening = cmd.opening.min(gripper.max_opening);
        let shape = Cuboid::new(Vec3::new(
            gripper.finger_thickness * 0.5,
            gripper.jaw_size * 0.5,
            gripper.finger_length * 0.5,
        ));
        let mut fingers = Fingers {
            start: p - z * travel,
            x,
            z,
            rot,
            half_open: opening * 0.5,

            thickness: gripper.finger_thickness,
            length: gripper.finger_length,
            bodies: [RigidBodyHandle::invalid(); 2],
            down: [0.0; 2],
            inward: [0.0; 2],
            raise: 0.0,
        };
        for i in 0..2 {
            let pose = fingers.current(i);
            let w = world.physics_mut();
            let b = w.insert_body(RigidBodyBuilder::kinematic_position_based().pose(pose));
            w.insert_collider(
                ColliderBuilder::cuboid(
                    shape.half_extents.x,
                    shape.half_extents.y,
                    shape.half_extents.z,
                )
                .friction(robot.pad_friction),
                Some(b),
            );
            fingers.bodies[i] = b;
        }
        Ok(Self {
            models,
            robot,
            world,
            colliders,
            shape,
            fingers,
            travel,
            steps: 0,
        })
    }

    /// One physics step with the fingers moved to where they are now.
    fn step(&mut self) {
        for i in 0..2 {
            let pose = self.fingers.current(i);
            if let Some(b) = self
                .world
                .physics_mut()
                .bodies
                .get_mut(self.fingers.bodies[i])
            {
                b.set_next_kinematic_position(pose);
            }
        }
        self.world.step();
        self.steps += 1;
    }

    /// Contacts of a finger at `pose` closer than `prediction`.
    fn contacts(&self, pose: &Pose3, prediction: f32) -> Vec<(usize, Contact)> {
        contacts(&self.world, &self.colliders, pose, &self.shape, prediction)
    }

    /// 1. Descent: both fingers move down the approach, `move_step` a physics step, each
    ///    stopping where it would touch something. Returns which stopped on something
    ///    (`blocked`).
    fn descend(&mut self) -> [bool; 2] {
        let robot = self.robot;
        let mut blocked = [false; 2];
        let mut done = [false; 2];
        let budget = (self.travel / robot.move_step).ceil() as u32 + 2;
        for _ in 0..budget {
            for i in 0..2 {
                if done[i] {
                    continue;
                }
                let cand = (self.fingers.down[i] + robot.move_step).min(self.travel);
                let pose = self.fingers.pose(i, cand, 0.0);
                if !self.contacts(&pose, robot.touch_distance).is_empty() {
                    blocked[i] = true;
                    done[i] = true;
                    continue;
                }
                self.fingers.down[i] = cand;
                if cand >= self.travel {
                    done[i] = true;
                }
            }
            self.step();
            if done[0] && done[1] {
                break;
            }
        }
        blocked
    }

    /// 2. Closing: each finger moves inward, `close_step` a physics step, until its pad
    ///    face meets an object or the fingers meet; a `blocked` finger follows the surface
    ///    under it. Returns what each pad met and how squarely it pushes it
    ///    ([`pad_push`]).
    fn close(&mut self, blocked: [bool; 2]) -> [Option<(usize, f32)>; 2] {
        let robot = self.robot;
        let max_in = self.fingers.half_open;
        let mut face: [Option<(usize, f32)>; 2] = [None; 2];
        let mut done = [false; 2];
        let budget = (max_in / robot.close_step).ceil() as u32 + 2;
        for _ in 0..budget {
            for i in 0..2 {
                if done[i] {
                    continue;
                }
                let f = &self.fingers;
                let cand = (f.inward[i] + robot.close_step).min(max_in);
                let pose = f.pose(i, f.down[i], cand);
                let inward = f.inward_dir(i);
                let hit = self
                    .contacts(&pose, robot.touch_distance)
                    .into_iter()
                    .map(|(o, c)| (o, c.normal1.dot(inward)))
                    .filter(|&(_, cos)| cos >= FACE_COS)
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((o, _)) = hit {
                    let push =
                        pad_push(&self.world, &self.colliders, &pose, &self.shape, o, inward);
                    face[i] = Some((o, push));
                    done[i] = true;
                    continue;
                }
                self.fingers.inward[i] = cand;
                if blocked[i] {
                    self.fingers.down[i] = follow_surface(
                        &self.world,
                        &self.colliders,
                        &self.fingers,
                        i,
                        &self.shape,
                        robot,
                        self.travel,
                    );
                }
                if cand >= max_in {
                    done[i] = true;
                }
            }
            self.step();
            if done[0] && done[1] {
                break;
            }
        }
        face
    }

    /// 3. Grip: the object held by what the pads met (`face`, from [`Grasp::close`]), or
    ///    why none is: both pads on one object inside the friction cone, or a pinch of a
    ///    sheet's edge with the other finger resting on its top; then the grip's friction
    ///    must carry the object's weight.
    fn grip(&self, face: [Option<(usize, f32)>; 2]) -> Result<usize, GraspOutcome> {
        let robot = self.robot;
        let rests_on = |i: usize, o: usize| {
            self.contacts(
                &self.fingers.current(i),
                robot.touch_distance + robot.move_step,
            )
            .iter()
            .any(|(k, c)| *k == o && c.normal1.dot(self.fingers.z) >= FACE_COS)
        };
        let cone = |o: usize| {
            let mu = robot.pad_friction.min(self.models[o].friction);
            (mu, 1.0 / (1.0 + mu * mu).sqrt())
        };
        let grip: Result<usize, GraspOutcome> = match (face[0], face[1]) {
            (Some((a, ca)), Some((b, cb))) if a == b => {
                let (_, cos) = cone(a);
                if ca >= cos && cb >= cos {
                    Ok(a)
                } else {
                    Err(GraspOutcome::NotAntipodal)
                }
            }
            (Some(_), Some(_)) => Err(GraspOutcome::TwoObjects),
            (Some((o, c)), None) | (None, Some((o, c))) => {
                let other = if face[0].is_some() { 1 } else { 0 };
                if is_pinchable(&self.models[o]) && c >= cone(o).1 && rests_on(other, o) {
                    Ok(o)
                } else {
                    Err(GraspOutcome::OneFinger)
                }
            }
            (None, None) => Err(GraspOutcome::ClosedOnAir),
        };
        grip.and_then(|o| {
            let (mu, _) = cone(o);
            let mass = self
                .world
                .physics()
                .bodies
                .get(self.world.body(o))
                .map_or(f32::INFINITY, |b| b.mass());
            if mass * 9.81 <= 2.0 * mu * robot.grip_force_n {
                Ok(o)
            } else {
                Err(GraspOutcome::Slipped)
            }
        })
    }

    /// 4. Lift: the fingers, and the held object (made kinematic and carried), rise `lift`
    ///    straight up and hold still `hold_steps`. Returns the outcome, the object lifted
    ///    (it rose at least `min_lift`) and the others that rose with it (`carried`).
    fn lift(
        &mut self,
        grip: Result<usize, GraspOutcome>,
    ) -> (GraspOutcome, Option<usize>, Vec<usize>) {
        let robot = self.robot;
        let before: Vec<Pose3> = self.world.poses();
        let held = grip.ok();
        if let Some(o) = held {
            let h = self.world.body(o);
            if let Some(b) = self.world.physics_mut().bodies.get_mut(h) {
                b.set_body_type(RigidBodyType::KinematicPositionBased, true);
            }
        }
        let n = (robot.lift / robot.move_step).ceil().max(1.0) as u32;
        for k in 1..=(n + robot.hold_steps) {
            self.fingers.raise = robot.lift * (k.min(n) as f32 / n as f32);
            if let Some(o) = held {
                let h = self.world.body(o);
                let mut pose = before[o];
                pose.translation.z += self.fingers.raise;
                if let Some(b) = self.world.physics_mut().bodies.get_mut(h) {
                    b.set_next_kinematic_position(pose);
                }
            }
            self.step();
        }
        let after = self.world.poses();
        let rise = |i: usize| after[i].translation.z - before[i].translation.z;
        let (outcome, lifted) = match grip {
            Ok(o) if rise(o) >= robot.min_lift => (GraspOutcome::Lifted, Some(o)),
            Ok(_) => (GraspOutcome::Slipped, None),
            Err(e) => (e, None),
        };
        let carried: Vec<usize> = (0..self.models.len())
            .filter(|&i| Some(i) != lifted && rise(i) >= 0.5 * robot.min_lift)
            .collect();
        (outcome, lifted, carried)
    }

    /// 5. The pile settles again without the fingers and the `lifted` object: every
    ///    object's pose (`None` for the lifted one and those that fell off the table), the
    ///    objects that fell off, and the largest displacement from `poses` (where the pile
    ///    was before the grasp) of one left on the table; with the steps taken.
    fn settle(mut self, poses: &[Pose3], lifted: Option<usize>) -> Settled {
        if let Some(o) = lifted {
            self.world.remove_object(o);
        }
        for b in self.fingers.bodies {
            self.world.physics_mut().remove_body(b);
        }
        let report = self.world.settle();
        let steps = self.steps + report.steps;
        let end = self.world.poses();
        let mut fell_off = Vec::new();
        let mut out_poses = Vec::with_capacity(self.models.len());
        let mut max_displacement = 0.0f32;
        for (i, p) in end.iter().enumerate() {
            if Some(i) == lifted {
                out_poses.push(None);
            } else if p.translation.z < -0.01 || !p.translation.is_finite() {
                fell_off.push(i);
                out_poses.push(None);
            } else {
                max_displacement =
                    max_displacement.max((p.translation - poses[i].translation).length());
                out_poses.push(Some(*p));
            }
        }
        Settled {
            poses: out_poses,
            fell_off,
            max_displacement,
            steps,
        }
    }
}

/// What [`Grasp::settle`] leaves.
struct Settled {
    poses: Vec<Option<Pose3>>,
    fell_off: Vec<usize>,
    max_displacement: f32,
    steps: u32,
}

/// Executes `cmd` with `gripper`'s fingers moved as `robot` says on the pile `models` at
/// `poses` (see the module doc): returns what came of it and the settled poses
/// afterwards. Deterministic. Its phases are the stages of `Grasp` (this module).
pub fn execute(
    models: &[ObjectModel],
    poses: &[Pose3],
    cmd: &GripperCommand,
    gripper: &GripperConfig,
    robot: &RobotConfig,
    physics: &PhysicsConfig,
) -> Result<Execution, SimError> {
    robot.validate(gripper)?;
    cmd.validate()?;
    let mut grasp = Grasp::new(models, poses, cmd, gripper, robot, physics)?;
    let blocked = grasp.descend();
    let face = grasp.close(blocked);
    let grip = grasp.grip(face);
    let (outcome, lifted, carried) = grasp.lift(grip);
    let settled = grasp.settle(poses, lifted);
    Ok(Execution {
        outcome,
        lifted,
        touched: face.map(|h| h.map(|h| h.0)),
        blocked,
        carried,
        poses: settled.poses,
        fell_off: settled.fell_off,
        max_displacement: settled.max_displacement,
        steps: settled.steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_sim::test_support::block;

    fn lone_box() -> (Vec<ObjectModel>, Vec<Pose3>) {
        (
            vec![block(0.04, 0.02, 0.02)],
            vec![Pose3::from_translation(Vec3::new(0.0, 0.0, 0.02))],
        )
    }

    fn run(models: &[ObjectModel], poses: &[Pose3], cmd: GripperCommand) -> Execution {
        execute(
            models,
            poses,
            &cmd,
            &GripperConfig::baxter(),
            &RobotConfig::default(),
            &PhysicsConfig::default(),
        )
        .unwrap()
    }

    #[test]
    fn a_lone_box_is_picked_across_its_short_side() {
        let (m, p) = lone_box();
        let cmd = GripperCommand::top_down([0.0, 0.0, 0.02], std::f32::consts::FRAC_PI_2, 0.056);
        let e = run(&m, &p, cmd);
        assert_eq!(e.outcome, GraspOutcome::Lifted, "{e:?}");
        assert_eq!(e.lifted, Some(0));
        assert_eq!(e.poses, vec![None]);
        // Along its long side (8 cm) it does not fit the 75 mm gripper: both fingers
        // land on its top.
        let cmd = GripperCommand::top_down([0.0, 0.0, 0.02], 0.0, 0.075);
        let e = run(&m, &p, cmd);
        assert_ne!(e.outcome, GraspOutcome::Lifted, "{e:?}");
        assert!(e.blocked[0] && e.blocked[1]);
    }

    #[test]
    fn the_stages_alone_pick_a_lone_box_across_its_short_side() {
        let (m, p) = lone_box();
        let cmd = GripperCommand::top_down([0.0, 0.0, 0.02], std::f32::consts::FRAC_PI_2, 0.056);
        let (gripper, robot) = (GripperConfig::baxter(), RobotConfig::default());
        let physics = PhysicsConfig::default();
        let mut grasp = Grasp::new(&m, &p, &cmd, &gripper, &robot, &physics).unwrap();
        // Descent: both fingers pass beside the box down to the commanded depth.
        let blocked = grasp.descend();
        assert_eq!(blocked, [false; 2]);
        assert!(grasp.fingers.down.iter().all(|&d| d >= grasp.travel));
        // Closing: each pad meets one of the box's long faces, pushing straight.
        let face = grasp.close(blocked);
        for f in face {
            let (o, push) = f.unwrap();
            assert!(o == 0 && push > 0.99, "{face:?}");
        }
        // Grip, lift, settle.
        assert_eq!(grasp.grip(face), Ok(0));
        let (outcome, lifted, carried) = grasp.lift(Ok(0));
        assert_eq!((outcome, lifted), (GraspOutcome::Lifted, Some(0)));
        assert!(carried.is_empty());
        let steps = grasp.steps;
        let settled = grasp.settle(&p, lifted);
        assert_eq!(settled.poses, vec![None]);
        assert!(settled.fell_off.is_empty() && settled.steps >= steps);
    }

    #[test]
    fn the_grip_stage_alone_tells_the_failures_apart() {
        let (m, p) = lone_box();
        let cmd = GripperCommand::top_down([0.0, 0.0, 0.02], std::f32::consts::FRAC_PI_2, 0.056);
        let (gripper, robot) = (GripperConfig::baxter(), RobotConfig::default());
        let physics = PhysicsConfig::default();
        let grasp = Grasp::new(&m, &p, &cmd, &gripper, &robot, &physics).unwrap();
        assert_eq!(grasp.grip([None, None]), Err(GraspOutcome::ClosedOnAir));
        // A box is not a sheet: one pad on it is not a pinch.
        assert_eq!(
            grasp.grip([Some((0, 1.0)), None]),
            Err(GraspOutcome::OneFinger)
        );
        assert_eq!(
            grasp.grip([Some((0, 1.0)), Some((1, 1.0))]),
            Err(GraspOutcome::TwoObjects)
        );
        // Pushing 60 deg off the closing axis: outside the friction cone (atan 0.5).
        assert_eq!(
            grasp.grip([Some((0, 0.5)), Some((0, 1.0))]),
            Err(GraspOutcome::NotAntipodal)
        );
        assert_eq!(grasp.grip([Some((0, 1.0)), Some((0, 1.0))]), Ok(0));
    }

    #[test]
    fn a_grasp_beside_the_box_closes_on_air() {
        let (m, p) = lone_box();
        let cmd = GripperCommand::top_down([0.0, 0.12, 0.02], std::f32::consts::FRAC_PI_2, 0.05);
        let e = run(&m, &p, cmd);
        assert_eq!(e.outcome, GraspOutcome::ClosedOnAir, "{e:?}");
        assert!(e.lifted.is_none());
        let rest = e.poses[0].unwrap();
        assert!(
            (rest.translation - p[0].translation).length() < 0.002,
            "{rest:?}"
        );
    }

    #[test]
    fn grasping_the_bottom_of_a_stack_lifts_it_while_covered() {
        use mtgrasp_sim::labels::{LabelConfig, relations};
        use mtgrasp_sim::placed::PlacedPile;
        let models = vec![block(0.04, 0.02, 0.02), block(0.015, 0.015, 0.01)];
        let poses = vec![
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.02)),
            Pose3::from_translation(Vec3::new(0.02, 0.0, 0.0502)),
        ];
        let placed = PlacedPile::new(&models, &poses).unwrap();
        let rels = relations(&placed, &LabelConfig::default());
        assert!(
            rels.iter().any(|r| r.parent == 0 && r.child == 1),
            "{rels:?}"
        );
        // Aimed at the bottom box beside the top one: the lift succeeds physically, which
        // the trial rules count as "grasped while covered" (bench::trial).
        let cmd = GripperCommand::top_down([-0.02, 0.0, 0.02], std::f32::consts::FRAC_PI_2, 0.056);
        let e = run(&models, &poses, cmd);
        assert_eq!(e.outcome, GraspOutcome::Lifted, "{e:?}");
        assert_eq!(e.lifted, Some(0));
    }

    #[test]
    fn a_notebook_lying_flat_is_pinched_at_its_edge() {
        let m = mtgrasp_sim::test_support::notebook();
        let (lo, hi) = m.local_aabb();
        assert!(hi.y - lo.y > 0.06, "wider than the gripper");
        let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z))];
        let top = hi.z - lo.z;
        let edge = hi.y;
        let pinch = GripperCommand::top_down(
            [0.0, edge - 0.0035, (top - 0.02).max(0.001)],
            std::f32::consts::FRAC_PI_2,
            0.023,
        );
        let e = run(std::slice::from_ref(&m), &poses, pinch);
        assert_eq!(e.outcome, GraspOutcome::Lifted, "{e:?}");
        // Across its middle it is too wide: both fingers land on it.
        let across =
            GripperCommand::top_down([0.0, 0.0, 0.001], std::f32::consts::FRAC_PI_2, 0.075);
        let e = run(std::slice::from_ref(&m), &poses, across);
        assert_ne!(e.outcome, GraspOutcome::Lifted, "{e:?}");
    }

    /// A notebook propped up on a block along one long edge, the other on the table, as
    /// covers lie on what they hide: settled poses and the block.
    fn propped_notebook() -> (Vec<ObjectModel>, Vec<Pose3>) {
        let m = mtgrasp_sim::test_support::notebook();
        let (lo, hi) = m.local_aabb();
        let w = hi.y - lo.y;
        let models = vec![block(0.05, 0.005, 0.015), m];
        let tilt = (0.03f32 / (0.6 * w)).asin();
        let poses = vec![
            Pose3::from_translation(Vec3::new(0.0, 0.1 * w, 0.015)),
            Pose3::from_parts(
                Vec3::new(0.0, 0.0, 0.5 * 0.03 + 0.01),
                Quat::from_rotation_x(tilt),
            ),
        ];
        let mut world = PileWorld::new(&models, &poses, &PhysicsConfig::default()).unwrap();
        world.settle();
        (models, world.poses())
    }

    #[test]
    fn a_notebook_propped_on_a_block_is_pinched_at_either_long_edge() {
        use mtgrasp_sim::grasp::{Verdict, pinch};
        use mtgrasp_sim::placed::PlacedPile;
        let (models, poses) = propped_notebook();
        let placed = PlacedPile::new(&models, &poses).unwrap();
        let (lo, hi) = models[1].local_aabb();
        let robot = RobotConfig::default();
        let g = GripperConfig::baxter();
        // The raised edge (the sheet falls away inward: the finger resting on it climbs
        // while closing) and the edge on the table (the sheet rises inward: the resting
        // finger must follow it down to still touch it when the other pushes the edge).
        for (edge_y, raised) in [(hi.y - 0.004, true), (lo.y + 0.004, false)] {
            let surface = placed.poses[1].transform_point(Vec3::new(0.3 * lo.x, edge_y, hi.z));
            assert_eq!(surface.z > 0.03, raised, "{surface:?}");
            let label = pinch::evaluate(&placed, 1, surface, &g);
            assert_eq!(label.verdict, Verdict::Ok, "{label:?}");
            // The robot's command for it: tips `grasp_depth` below the seen edge.
            let cmd = command_for(&label, &g, &robot);
            let e = run(&models, &poses, cmd);
            assert_eq!(e.outcome, GraspOutcome::Lifted, "raised {raised}: {e:?}");
            assert_eq!(e.lifted, Some(1));
        }
    }

    /// The robot's command for a label: top-down at its centre, the fingertips the
    /// gripper's `grasp_depth` below the height seen there.
    fn command_for(
        label: &mtgrasp_sim::grasp::Grasp3d,
        gripper: &GripperConfig,
        robot: &RobotConfig,
    ) -> GripperCommand {
        GripperCommand::top_down(
            [
                label.centre[0],
                label.centre[1],
                (label.surface_height - gripper.grasp_depth).max(robot.table_clearance),
            ],
            label.angle,
            label.opening,
        )
    }

    #[test]
    fn a_tape_is_lifted_by_its_wall_all_around_the_ring() {
        use mtgrasp_data::{VMRD_CLASSES, class_index};
        use mtgrasp_sim::grasp::{Verdict, evaluate};
        use mtgrasp_sim::placed::PlacedPile;
        let c = class_index(&VMRD_CLASSES, "tape").unwrap();
        let m =
            mtgrasp_sim::library::generate(c, &mut mtgrasp_sim::rng::pile_rng(1, 1, 0, 0)).unwrap();
        let (lo, hi) = m.local_aabb();
        let models = vec![m];
        let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z))];
        let placed = PlacedPile::new(&models, &poses).unwrap();
        let robot = RobotConfig::default();
        let g = GripperConfig::baxter();
        // Radial grasps on the wall at 16 places, on and between the ring's 12 segments:
        // the finger in the hole passes the segments' corners a few millimetres away,
        // which must not count as touching them.
        for k in 0..16 {
            let a = k as f32 / 16.0 * std::f32::consts::TAU;
            let r = hi.x - 0.004;
            let top = placed
                .ray_object(0, Vec3::new(r * a.cos(), r * a.sin(), 1.0), -Vec3::Z, 2.0)
                .map(|(t, _)| Vec3::new(r * a.cos(), r * a.sin(), 1.0 - t))
                .unwrap();
            let label = evaluate(&placed, 0, top, a, &g);
            assert_eq!(label.verdict, Verdict::Ok, "{k}: {label:?}");
            let e = run(&models, &poses, command_for(&label, &g, &robot));
            assert_eq!(e.outcome, GraspOutcome::Lifted, "{k}: {e:?}");
        }
    }

    #[test]
    fn an_upright_cup_is_lifted_by_its_wall_all_around() {
        use mtgrasp_data::{VMRD_CLASSES, class_index};
        use mtgrasp_sim::grasp::{Verdict, evaluate};
        use mtgrasp_sim::placed::PlacedPile;
        let c = class_index(&VMRD_CLASSES, "cup").unwrap();
        let robot = RobotConfig::default();
        let g = GripperConfig::baxter();
        let mut kept = 0;
        for seed in 0..3 {
            let m =
                mtgrasp_sim::library::generate(c, &mut mtgrasp_sim::rng::pile_rng(seed, 2, 0, 0))
                    .unwrap();
            let (lo, hi) = m.local_aabb();
            let models = vec![m];
            let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z))];
            let placed = PlacedPile::new(&models, &poses).unwrap();
            // The wall's axis and radius (the handle sticks out at +x).
            let outer = 0.5 * (hi.y - lo.y);
            let axis = Vec3::new(lo.x + outer, 0.5 * (lo.y + hi.y), 0.0);
            let r = outer - 0.0025;
            // Radial grasps across the wall at 9 places, 60 deg or more from the handle
            // (whose arc the outer pad meets first near it).
            for k in 2..11 {
                let a = k as f32 / 12.0 * std::f32::consts::TAU;
                let at = axis + Vec3::new(r * a.cos(), r * a.sin(), 1.0);
                let (t, _) = placed.ray_object(0, at, -Vec3::Z, 2.0).unwrap();
                let label = evaluate(&placed, 0, at - Vec3::Z * t, a, &g);
                if label.verdict != Verdict::Ok {
                    continue;
                }
                kept += 1;
                let e = run(&models, &poses, command_for(&label, &g, &robot));
                assert_eq!(e.outcome, GraspOutcome::Lifted, "{seed} {k}: {e:?}");
            }
        }
        assert!(kept >= 20, "only {kept} of 27 wall grasps labelled");
    }

    #[test]
    fn only_objects_within_the_touch_distance_are_touched() {
        // A tilted, turned block and a finger at many poses around it: every pair that
        // `contacts` reports is really that close (parry's own distance query), however
        // the boxes meet (parry's box-box contact reports corner-to-corner pairs from
        // its separating-axis bound, millimetres short of their distance).
        let models = vec![block(0.02, 0.012, 0.008)];
        let rot = Quat::from_rotation_z(0.5) * Quat::from_rotation_x(0.35);
        let poses = vec![Pose3::from_parts(Vec3::new(0.0, 0.0, 0.03), rot)];
        let world = PileWorld::new(&models, &poses, &PhysicsConfig::default()).unwrap();
        let colliders = object_colliders(&world);
        let shape = Cuboid::new(Vec3::new(0.004, 0.01, 0.025));
        let col = world.physics().colliders.get(colliders[0].0).unwrap();
        let prediction = 0.0005;
        let mut rng = mtgrasp_sim::rng::pile_rng(5, 0, 0, 0);
        let mut reported = 0;
        for _ in 0..20_000 {
            use rand::RngExt;
            let p = Vec3::new(
                rng.random_range(-0.06..0.06),
                rng.random_range(-0.06..0.06),
                rng.random_range(0.0..0.09),
            );
            let q = Quat::from_rotation_z(rng.random_range(0.0..3.2));
            let pose = Pose3::from_parts(p, q);
            let got = contacts(&world, &colliders, &pose, &shape, prediction);
            let dist = query::distance(&pose, &shape, col.position(), col.shape())
                .unwrap()
                .distance;
            // (The two queries agree to about 10 micrometres at the boundary.)
            if !got.is_empty() {
                assert!(dist <= prediction + 1e-5, "{pose:?}: {dist} {got:?}");
            } else {
                assert!(dist >= prediction - 1e-5, "{pose:?}: {dist}");
            }
            reported += got.len();
        }
        assert!(reported > 0);
    }

    #[test]
    fn executing_is_deterministic() {
        let (m, p) = lone_box();
        let cmd = GripperCommand::top_down([0.003, 0.004, 0.02], 1.4, 0.06);
        assert_eq!(run(&m, &p, cmd), run(&m, &p, cmd));
    }
}
