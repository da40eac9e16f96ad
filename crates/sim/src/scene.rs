//! One synthetic scene from start to end: choose objects, drop them, settle, render,
//! label; and the stored world state that lets the scene be rendered or simulated again.

use crate::SimError;
use crate::camera::{Camera, CameraConfig, CameraRecord};
use crate::grasp::{Grasp3d, GraspConfig, Verdict, sample_grasps};
use crate::labels::{LabelConfig, Relation, Visibility, relations, visibility};
use crate::library::{ObjectModel, generate};
use crate::placed::PlacedScene;
use crate::render::{Frame, Lighting, RenderInput, SensorConfig, render, visible_pixel_count};
use crate::rng::{PixelNoise, scene_rng};
use crate::shapes::{PoseRecord, mapped_aabb};
use crate::texture::TableLook;
use crate::world::{PhysicsConfig, PileWorld};
use mtgrasp_data::{VMRD_CLASSES, class_index};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::{Pose3, Vec3};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// What kind of pile a scene is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneKind {
    /// Objects spread out on the table, little overlap (the paper's CS scenes).
    Cluttered,
    /// Objects dropped onto each other, 2-5 levels (SS).
    Stacking,
    /// A chosen target fully covered by another object (IS).
    Invisible,
    /// One object (Cornell-like).
    Single,
    /// Each scene draws one of cluttered / stacking / invisible.
    Mixed,
}

impl SceneKind {
    /// All kinds, in the order of their names.
    pub const ALL: [SceneKind; 5] = [
        SceneKind::Cluttered,
        SceneKind::Stacking,
        SceneKind::Invisible,
        SceneKind::Single,
        SceneKind::Mixed,
    ];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Cluttered => "cluttered",
            SceneKind::Stacking => "stacking",
            SceneKind::Invisible => "invisible",
            SceneKind::Single => "single",
            SceneKind::Mixed => "mixed",
        }
    }
}

impl fmt::Display for SceneKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for SceneKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let key = s.trim().to_lowercase();
        SceneKind::ALL
            .into_iter()
            .find(|k| k.name() == key)
            .ok_or_else(|| {
                format!("unknown scene kind {s:?} (cluttered, stacking, invisible, single, mixed)")
            })
    }
}

/// Everything that decides how scenes look.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneConfig {
    /// The kind of scene.
    pub kind: SceneKind,
    /// Objects per scene, inclusive range (single scenes always have one).
    pub objects: (u32, u32),
    /// Camera placement and intrinsics.
    pub camera: CameraConfig,
    /// Physics.
    pub physics: PhysicsConfig,
    /// Sensor imperfections.
    pub sensor: SensorConfig,
    /// Label thresholds.
    pub labels: LabelConfig,
    /// Grasp sampling.
    pub grasps: GraspConfig,
    /// Tries per scene when it does not settle or does not meet its kind (target not
    /// hidden, no stack); the last try is kept and flagged.
    pub max_attempts: u32,
    /// Weights of cluttered, stacking and invisible in mixed scenes.
    pub mixed_weights: [f32; 3],
    /// Images showing the same physical object in single-object scenes (Cornell has a few
    /// images per object, which object-wise splits rely on); 1 = a new object every scene.
    pub images_per_object: u32,
    /// The classes objects are drawn from, as indices into [`VMRD_CLASSES`] (see
    /// [`class_indices`] to build it from names); `None` (the default) draws from all 31.
    /// A pile never repeats a class while the list has unused ones. Invisible scenes (and
    /// mixed scenes, which include them) hide one of [`HIDEABLE_CLASSES`] under one of
    /// [`COVER_CLASSES`], so the list must hold one of each for them. Data sets keep the
    /// 31-class VMRD list either way; the other classes simply never occur.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classes: Option<Vec<usize>>,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            kind: SceneKind::Mixed,
            objects: (2, 5),
            camera: CameraConfig::default(),
            physics: PhysicsConfig::default(),
            sensor: SensorConfig::default(),
            labels: LabelConfig::default(),
            grasps: GraspConfig::default(),
            max_attempts: 4,
            mixed_weights: [0.4, 0.4, 0.2],
            images_per_object: 4,
            classes: None,
        }
    }
}

impl SceneConfig {
    /// Checks every setting.
    pub fn validate(&self) -> Result<(), SimError> {
        let (lo, hi) = self.objects;
        if lo == 0 || hi < lo || hi > 20 {
            return Err(SimError::invalid(format!(
                "objects per scene {lo}-{hi}: need 1 <= min <= max <= 20"
            )));
        }
        if self.kind == SceneKind::Invisible && hi < 2 {
            return Err(SimError::invalid(
                "invisible scenes need at least 2 objects",
            ));
        }
        if self.max_attempts == 0 || self.max_attempts > 100 {
            return Err(SimError::invalid(
                "attempts per scene must be within 1..100",
            ));
        }
        if self.images_per_object == 0 {
            return Err(SimError::invalid("images per object must be at least 1"));
        }
        let w = self.mixed_weights;
        if !w.iter().all(|v| v.is_finite() && *v >= 0.0) || w.iter().sum::<f32>() <= 0.0 {
            return Err(SimError::invalid(
                "mixed weights must be >= 0 and not all 0",
            ));
        }
        self.validate_classes()?;
        self.camera.validate()?;
        self.physics.validate()?;
        self.sensor.validate()?;
        self.labels.validate()?;
        self.grasps.validate()
    }
}

impl SceneConfig {
    /// The classes objects are drawn from: [`SceneConfig::classes`], or every VMRD class.
    pub fn class_pool(&self) -> Vec<usize> {
        self.classes
            .clone()
            .unwrap_or_else(|| (0..VMRD_CLASSES.len()).collect())
    }

    fn validate_classes(&self) -> Result<(), SimError> {
        let Some(list) = &self.classes else {
            return Ok(());
        };
        if list.is_empty() {
            return Err(SimError::invalid("the class list is empty"));
        }
        for (i, &c) in list.iter().enumerate() {
            if c >= VMRD_CLASSES.len() {
                return Err(SimError::invalid(format!(
                    "class index {c} is not a VMRD class (0..{})",
                    VMRD_CLASSES.len()
                )));
            }
            if list[..i].contains(&c) {
                return Err(SimError::invalid(format!(
                    "class {:?} is listed twice",
                    VMRD_CLASSES[c]
                )));
            }
        }
        let hides = match self.kind {
            SceneKind::Invisible => true,
            SceneKind::Mixed => self.mixed_weights[2] > 0.0,
            _ => false,
        };
        if hides {
            let has = |names: &[&str]| !classes_in_pool(names, list).is_empty();
            if !has(&COVER_CLASSES) || !has(&HIDEABLE_CLASSES) {
                return Err(SimError::invalid(format!(
                    "{} scenes hide a small object under a cover: the class list needs one of \
                     {} and one of {} (or choose the cluttered or stacking kind)",
                    self.kind,
                    COVER_CLASSES.join(", "),
                    HIDEABLE_CLASSES.join(", ")
                )));
            }
        }
        Ok(())
    }
}

/// Class indices (into [`VMRD_CLASSES`]) of class names, matched as
/// [`mtgrasp_data::class_index`] does (trimmed, case-insensitive), for
/// [`SceneConfig::classes`]. Errors on an empty list, an unknown name (listing the VMRD
/// classes) and a class named twice.
pub fn class_indices<S: AsRef<str>>(names: &[S]) -> Result<Vec<usize>, SimError> {
    if names.is_empty() {
        return Err(SimError::invalid("the class list is empty"));
    }
    let mut out = Vec::with_capacity(names.len());
    for name in names {
        let name = name.as_ref();
        let c = class_index(&VMRD_CLASSES, name).ok_or_else(|| {
            SimError::invalid(format!(
                "unknown class {name:?}; the VMRD classes are: {}",
                VMRD_CLASSES.join(", ")
            ))
        })?;
        if out.contains(&c) {
            return Err(SimError::invalid(format!(
                "class {:?} is listed twice",
                VMRD_CLASSES[c]
            )));
        }
        out.push(c);
    }
    Ok(out)
}

/// The full world state of one scene, enough to render it again or simulate it again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneState {
    /// Version of this layout.
    pub format_version: u32,
    /// Run seed.
    pub seed: u64,
    /// Scene index within the run (0-based).
    pub scene_index: u64,
    /// Which try produced this scene (0-based).
    pub attempt: u32,
    /// The kind of this scene (never `mixed`).
    pub kind: SceneKind,
    /// Whether physics came to rest within the step budget.
    pub settled: bool,
    /// Physics steps taken.
    pub settle_steps: u32,
    /// Whether the scene meets its kind (stacking: some object lies on another;
    /// invisible: the target is fully hidden; single: the object has a kept grasp;
    /// cluttered: always).
    pub kind_satisfied: bool,
    /// For invisible scenes, the hidden target (object index).
    pub target: Option<usize>,
    /// The physical object shown, for object-wise splits (single-object scenes).
    pub object_key: Option<String>,
    /// The camera.
    pub camera: CameraRecord,
    /// The light.
    pub lighting: Lighting,
    /// The table top's look.
    pub table: TableLook,
    /// The physics settings used.
    pub physics: PhysicsConfig,
    /// The sensor settings used.
    pub sensor: SensorConfig,
    /// Objects: model, drop pose, settled pose, what the camera sees.
    pub objects: Vec<ObjectState>,
    /// "Lies on" relations between objects (all objects, hidden ones included).
    pub relations: Vec<Relation>,
    /// Grasps in the world: kept ones (`verdict` ok) and sampled negatives.
    pub grasps: Vec<Grasp3d>,
}

/// One object of a [`SceneState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    /// Annotation id (VMRD `<index>`): the object's position in the scene plus one.
    pub index: u32,
    /// Class name.
    pub class_name: String,
    /// Shape, looks, physics.
    pub model: ObjectModel,
    /// Pose it was dropped from.
    pub initial_pose: PoseRecord,
    /// Pose at rest (object to world).
    pub pose: PoseRecord,
    /// What the camera sees of it.
    pub visibility: Visibility,
}

/// A generated scene: its world state and the rendered frame.
pub struct GeneratedScene {
    /// World state and labels.
    pub state: SceneState,
    /// The rendered RGB-D frame.
    pub frame: Frame,
}

/// Current layout version of [`SceneState`].
pub const SCENE_FORMAT_VERSION: u32 = 1;

const STREAM_SCENE: u64 = 0;
const STREAM_GRASPS: u64 = 1;
const STREAM_OBJECT: u64 = 2;
const NOISE_RGB: u64 = 1;
const NOISE_DEPTH: u64 = 2;

/// Generates scene `index` of a run with seed `seed`. Deterministic: depends on nothing
/// but the arguments.
pub fn generate_scene(
    cfg: &SceneConfig,
    seed: u64,
    index: u64,
) -> Result<GeneratedScene, SimError> {
    cfg.validate()?;
    for attempt in 0..cfg.max_attempts {
        let last = attempt + 1 == cfg.max_attempts;
        if let Some(g) = attempt_scene(cfg, seed, index, attempt, last)? {
            return Ok(g);
        }
    }
    Err(SimError::invalid("no attempt was made"))
}

/// One try at a scene. Unless it is the `last` try, a scene that does not settle or does
/// not meet its kind is abandoned (`None`) as soon as that is known, before rendering.
fn attempt_scene(
    cfg: &SceneConfig,
    seed: u64,
    index: u64,
    attempt: u32,
    last: bool,
) -> Result<Option<GeneratedScene>, SimError> {
    let mut rng = scene_rng(seed, index, attempt, STREAM_SCENE);
    let kind = match cfg.kind {
        SceneKind::Mixed => {
            let w = cfg.mixed_weights;
            let r = rng.random_range(0.0..w.iter().sum::<f32>());
            if r < w[0] {
                SceneKind::Cluttered
            } else if r < w[0] + w[1] {
                SceneKind::Stacking
            } else {
                SceneKind::Invisible
            }
        }
        k => k,
    };
    let single = kind == SceneKind::Single;
    let camera = cfg.camera.sample(&mut rng, single);
    let lighting = Lighting::sample(&mut rng);
    let table = table_material(&mut rng);
    let view = camera.centre().z
        * (camera.intrinsics.width as f32 / (2.0 * camera.intrinsics.fx))
            .min(camera.intrinsics.height as f32 / (2.0 * camera.intrinsics.fy));
    let spread = 0.8 * view;

    let n = if single {
        1
    } else {
        let (lo, hi) = cfg.objects;
        let lo = if kind == SceneKind::Invisible {
            lo.max(2)
        } else {
            lo
        };
        rng.random_range(lo..=hi.max(lo)) as usize
    };
    let mut object_key = None;
    let (models, poses, target) = match kind {
        SceneKind::Single => {
            let object = index / cfg.images_per_object as u64;
            let mut orng = scene_rng(seed, object, 0, STREAM_OBJECT);
            // Cornell shows graspable objects: redraw an object whose footprint is wider
            // than the gripper in both directions (a sheet of paper, a big towel).
            let fits = cfg.grasps.gripper.max_opening - 2.0 * cfg.grasps.gripper.clearance;
            let pool = cfg.class_pool();
            let mut model = generate(pool[orng.random_range(0..pool.len())], &mut orng)?;
            for _ in 0..32 {
                let (lo, hi) = model.local_aabb();
                if (hi.x - lo.x).min(hi.y - lo.y) <= fits {
                    break;
                }
                model = generate(pool[orng.random_range(0..pool.len())], &mut orng)?;
            }
            object_key = Some(format!("synth-{seed}-{object}"));
            let rot = rest_rotation(&mut rng, 0.1);
            let j = 0.03;
            let xy = Vec3::new(rng.random_range(-j..j), rng.random_range(-j..j), 0.0);
            let pose = drop_pose(&model, rot, xy, 0.0);
            (vec![model], vec![pose], None)
        }
        SceneKind::Cluttered => {
            let models = random_models(&mut rng, &cfg.class_pool(), n)?;
            let poses = scatter(&mut rng, &models, spread, 0.0, &mut Vec::new(), 0.25);
            (models, poses, None)
        }
        SceneKind::Stacking => {
            let mut models = random_models(&mut rng, &cfg.class_pool(), n)?;
            let levels = rng.random_range(2..=n.clamp(2, 5)).min(n);
            // The largest footprints at the bottom of the stack.
            models[..levels].sort_by(|a, b| footprint(b).total_cmp(&footprint(a)));
            let mut poses = Vec::with_capacity(n);
            let mut occupied = Vec::new();
            let mut xy = Vec3::new(
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
                0.0,
            );
            let mut top = 0.0f32;
            for m in &models[..levels] {
                let rot = rest_rotation(&mut rng, 0.0);
                let pose = drop_pose(m, rot, xy, top + 0.004);
                let (lo, hi) = rotated_extent(m, rot);
                top = pose.translation.z + hi.z;
                let shift = 0.25 * (hi - lo).truncate().min_element() * 0.5;
                occupied.push((xy, 0.5 * (hi - lo).truncate().length()));
                poses.push(pose);
                xy += Vec3::new(
                    rng.random_range(-shift..=shift),
                    rng.random_range(-shift..=shift),
                    0.0,
                );
            }
            poses.extend(scatter(
                &mut rng,
                &models[levels..],
                spread,
                0.0,
                &mut occupied,
                0.2,
            ));
            (models, poses, None)
        }
        SceneKind::Invisible => {
            let (cover, hidden) = cover_and_target(&mut rng, &cfg.class_pool())?;
            let yaw = rng.random_range(0.0..std::f32::consts::TAU);
            let xy = Vec3::new(
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
                0.0,
            );
            let rot_t = Quat::from_rotation_z(yaw) * hidden.1;
            let pose_t = drop_pose(&hidden.0, rot_t, xy, 0.0);
            let (_, hi_t) = rotated_extent(&hidden.0, rot_t);
            let rot_c = Quat::from_rotation_z(yaw);
            let pose_c = drop_pose(&cover, rot_c, xy, pose_t.translation.z + hi_t.z + 0.003);
            let (lo_c, hi_c) = rotated_extent(&cover, rot_c);
            let mut occupied = vec![(xy, 0.5 * (hi_c - lo_c).truncate().length())];
            let mut models = vec![hidden.0, cover];
            let mut poses = vec![pose_t, pose_c];
            let others = random_models(&mut rng, &cfg.class_pool(), n - 2)?;
            poses.extend(scatter(&mut rng, &others, spread, 0.0, &mut occupied, 0.2));
            models.extend(others);
            (models, poses, Some(0))
        }
        SceneKind::Mixed => unreachable!("mixed is resolved above"),
    };

    let mut world = PileWorld::new(&models, &poses, &cfg.physics)?;
    let report = world.settle();
    let rest = world.poses();
    // Something that left the table top did not settle in a useful place.
    let on_table = rest
        .iter()
        .all(|p| p.translation.z > -0.01 && p.translation.is_finite());
    let settled = report.settled && on_table;
    if !settled && !last {
        return Ok(None);
    }
    let placed = PlacedScene::new(&models, &rest)?;
    let rels = relations(&placed, &cfg.labels);
    let kind_satisfied = match (kind, target) {
        (SceneKind::Stacking, _) => !rels.is_empty(),
        (SceneKind::Invisible, Some(t)) => visible_pixel_count(&placed, &camera, t) == 0,
        _ => true,
    };
    if !kind_satisfied && !last {
        return Ok(None);
    }

    let mut state = SceneState {
        format_version: SCENE_FORMAT_VERSION,
        seed,
        scene_index: index,
        attempt,
        kind,
        settled,
        settle_steps: report.steps,
        kind_satisfied,
        target,
        object_key,
        camera: camera.record(),
        lighting,
        table,
        physics: cfg.physics.clone(),
        sensor: cfg.sensor.clone(),
        objects: models
            .iter()
            .zip(&poses)
            .zip(&rest)
            .enumerate()
            .map(|(i, ((m, p0), p))| ObjectState {
                index: i as u32 + 1,
                class_name: m.class_name().to_string(),
                model: m.clone(),
                initial_pose: PoseRecord::from_pose(p0),
                pose: PoseRecord::from_pose(p),
                visibility: Visibility {
                    visible_pixels: 0,
                    footprint_pixels: 0,
                    visible_fraction: 0.0,
                    bbox: None,
                    annotated: false,
                    difficult: false,
                },
            })
            .collect(),
        relations: rels,
        grasps: Vec::new(),
    };
    let frame = state.render_placed(&placed, &camera)?;
    let vis = visibility(&frame, &cfg.labels);
    let annotated: Vec<bool> = vis.iter().map(|v| v.annotated).collect();
    let mut grng = scene_rng(seed, index, attempt, STREAM_GRASPS);
    state.grasps = sample_grasps(&placed, &frame, &camera, &annotated, &cfg.grasps, &mut grng);
    if kind == SceneKind::Single && state.positive_grasps().next().is_none() {
        // A single-object (Cornell) image is only useful with a graspable view.
        if !last {
            return Ok(None);
        }
        state.kind_satisfied = false;
    }
    for (o, v) in state.objects.iter_mut().zip(vis) {
        o.visibility = v;
    }
    Ok(Some(GeneratedScene { state, frame }))
}

impl SceneState {
    /// The camera.
    pub fn camera(&self) -> Result<Camera, SimError> {
        self.camera.camera()
    }

    /// Object models, in scene order.
    pub fn models(&self) -> Vec<ObjectModel> {
        self.objects.iter().map(|o| o.model.clone()).collect()
    }

    /// Settled poses, in scene order.
    pub fn poses(&self) -> Result<Vec<Pose3>, SimError> {
        self.objects.iter().map(|o| o.pose.to_pose()).collect()
    }

    /// Checks a state read from a file.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.format_version != SCENE_FORMAT_VERSION {
            return Err(SimError::invalid(format!(
                "scene format version {} (this build reads {SCENE_FORMAT_VERSION})",
                self.format_version
            )));
        }
        self.camera()?;
        self.physics.validate()?;
        self.sensor.validate()?;
        for o in &self.objects {
            o.model.validate()?;
            o.pose.to_pose()?;
            o.initial_pose.to_pose()?;
        }
        let n = self.objects.len();
        if self.relations.iter().any(|r| r.parent >= n || r.child >= n)
            || self.grasps.iter().any(|g| g.object >= n)
            || self.target.is_some_and(|t| t >= n)
        {
            return Err(SimError::invalid("an object reference is out of range"));
        }
        Ok(())
    }

    /// Renders the settled world again (bit-identical to the original frame).
    pub fn render(&self) -> Result<Frame, SimError> {
        self.validate()?;
        let models = self.models();
        let placed = PlacedScene::new(&models, &self.poses()?)?;
        self.render_placed(&placed, &self.camera()?)
    }

    fn render_placed(&self, placed: &PlacedScene, camera: &Camera) -> Result<Frame, SimError> {
        let input = RenderInput {
            camera,
            lighting: &self.lighting,
            table: &self.table,
            sensor: &self.sensor,
            rgb_noise: PixelNoise::new(self.seed, self.scene_index, self.attempt, NOISE_RGB),
            depth_noise: PixelNoise::new(self.seed, self.scene_index, self.attempt, NOISE_DEPTH),
        };
        Ok(render(placed, &input))
    }

    /// Drops the objects again from their initial poses and settles them: the settled
    /// poses (bit-identical to the stored ones on any IEEE-754 machine).
    pub fn resimulate(&self) -> Result<Vec<Pose3>, SimError> {
        self.validate()?;
        let models = self.models();
        let start: Vec<Pose3> = self
            .objects
            .iter()
            .map(|o| o.initial_pose.to_pose())
            .collect::<Result<_, _>>()?;
        let mut world = PileWorld::new(&models, &start, &self.physics)?;
        world.settle();
        Ok(world.poses())
    }

    /// The kept (positive) grasps.
    pub fn positive_grasps(&self) -> impl Iterator<Item = &Grasp3d> {
        self.grasps.iter().filter(|g| g.verdict == Verdict::Ok)
    }
}

/// `n` models of random classes from `pool`, distinct while the pool lasts.
fn random_models(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
    n: usize,
) -> Result<Vec<ObjectModel>, SimError> {
    let mut classes = pool.to_vec();
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let c = if k < classes.len() {
            let j = rng.random_range(k..classes.len());
            classes.swap(k, j);
            classes[k]
        } else {
            pool[rng.random_range(0..pool.len())]
        };
        out.push(generate(c, rng)?);
    }
    Ok(out)
}

/// Classes that can cover another object in invisible scenes.
pub const COVER_CLASSES: [&str; 4] = ["towel", "paper", "notebook", "box"];
/// Classes small and flat enough to be hidden under a cover in invisible scenes.
pub const HIDEABLE_CLASSES: [&str; 14] = [
    "apple",
    "pen",
    "mouse",
    "charger",
    "card",
    "watch",
    "tape",
    "wallet",
    "mobile phone",
    "badminton",
    "glasses",
    "toothbrush",
    "knife",
    "screwdriver",
];

/// The class indices of `names` (VMRD class names) that are in `pool`, in `names` order.
fn classes_in_pool(names: &[&str], pool: &[usize]) -> Vec<usize> {
    names
        .iter()
        .filter_map(|n| class_index(&VMRD_CLASSES, n))
        .filter(|c| pool.contains(c))
        .collect()
}

/// A cover object and a target (with its rest rotation) that fits under it with margin,
/// both of classes in `pool`.
fn cover_and_target(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
) -> Result<(ObjectModel, (ObjectModel, Quat)), SimError> {
    let (covers, hideable) = (
        classes_in_pool(&COVER_CLASSES, pool),
        classes_in_pool(&HIDEABLE_CLASSES, pool),
    );
    if covers.is_empty() || hideable.is_empty() {
        return Err(SimError::invalid(
            "invisible scenes need a cover class and a hideable class in the class list",
        ));
    }
    let margin = 0.02;
    let mut best = None;
    for _ in 0..40 {
        let cover = generate(covers[rng.random_range(0..covers.len())], rng)?;
        let target = generate(hideable[rng.random_range(0..hideable.len())], rng)?;
        let (clo, chi) = cover.local_aabb();
        let (tlo, thi) = target.local_aabb();
        let (cs, ts) = (chi - clo, thi - tlo);
        // Aligned or turned by 90 degrees about z.
        let straight = ts.x + 2.0 * margin <= cs.x && ts.y + 2.0 * margin <= cs.y;
        let turned = ts.y + 2.0 * margin <= cs.x && ts.x + 2.0 * margin <= cs.y;
        if straight || turned {
            let rot = if straight {
                Quat::IDENTITY
            } else {
                Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)
            };
            return Ok((cover, (target, rot)));
        }
        best.get_or_insert((cover, (target, Quat::IDENTITY)));
    }
    best.ok_or_else(|| SimError::invalid("no cover found"))
}

/// A resting orientation: the model's natural pose turned about z, slightly tilted; with
/// probability `tumble` a uniformly random orientation instead.
fn rest_rotation(rng: &mut ChaCha8Rng, tumble: f64) -> Quat {
    if tumble > 0.0 && rng.random_bool(tumble) {
        // Shoemake's uniform random rotation.
        let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
        let tau = std::f32::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        return Quat::from_xyzw(
            a * (tau * u2).sin(),
            a * (tau * u2).cos(),
            b * (tau * u3).sin(),
            b * (tau * u3).cos(),
        )
        .normalize();
    }
    let yaw = rng.random_range(0.0..std::f32::consts::TAU);
    let tilt_axis = rng.random_range(0.0..std::f32::consts::TAU);
    let tilt = rng.random_range(0.0..0.08f32);
    let axis = Vec3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0);
    let flip = if rng.random_bool(0.1) {
        Quat::from_rotation_x(std::f32::consts::PI)
    } else {
        Quat::IDENTITY
    };
    (Quat::from_axis_angle(axis, tilt) * Quat::from_rotation_z(yaw) * flip).normalize()
}

/// The object-frame bounding box turned by `rot`: `(min, max)` offsets from the origin.
fn rotated_extent(m: &ObjectModel, rot: Quat) -> (Vec3, Vec3) {
    mapped_aabb(m.local_aabb(), |c| rot * c)
}

/// The pose that puts a model's lowest point `gap + 3 mm` above `floor` at `xy`.
fn drop_pose(m: &ObjectModel, rot: Quat, xy: Vec3, floor: f32) -> Pose3 {
    let (lo, _) = rotated_extent(m, rot);
    Pose3::from_parts(Vec3::new(xy.x, xy.y, floor - lo.z + 0.003), rot)
}

/// Area of a model's bounding box seen from above, m^2.
fn footprint(m: &ObjectModel) -> f32 {
    let (lo, hi) = m.local_aabb();
    (hi.x - lo.x) * (hi.y - lo.y)
}

/// Scatters models over a disc of radius `spread` with little overlap. `occupied` holds
/// `(centre, radius)` of what is already there and grows. Objects that find no free spot
/// are dropped onto the others (from above the highest so far).
fn scatter(
    rng: &mut ChaCha8Rng,
    models: &[ObjectModel],
    spread: f32,
    floor: f32,
    occupied: &mut Vec<(Vec3, f32)>,
    tumble: f64,
) -> Vec<Pose3> {
    let mut poses = Vec::with_capacity(models.len());
    let mut stack_top = floor + 0.15;
    for m in models {
        let rot = rest_rotation(rng, tumble);
        let (lo, hi) = rotated_extent(m, rot);
        let r = 0.5 * (hi - lo).truncate().length();
        let mut spot = None;
        for _ in 0..60 {
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            let max_rho = (spread - 0.5 * r).max(0.01);
            let rho = max_rho * rng.random_range(0.0f32..1.0).sqrt();
            let p = Vec3::new(rho * a.cos(), rho * a.sin(), 0.0);
            if occupied
                .iter()
                .all(|(c, rc)| (p - *c).length() >= 0.8 * (r + rc))
            {
                spot = Some(p);
                break;
            }
        }
        let pose = match spot {
            Some(p) => drop_pose(m, rot, p, floor),
            None => {
                let a = rng.random_range(0.0..std::f32::consts::TAU);
                let p = Vec3::new(0.05 * a.cos(), 0.05 * a.sin(), 0.0);
                let pose = drop_pose(m, rot, p, stack_top);
                stack_top = pose.translation.z + hi.z + 0.01;
                pose
            }
        };
        occupied.push((pose.translation.with_z(0.0), r));
        poses.push(pose);
    }
    poses
}

/// A random table top: wood, light laminate (Cornell-like), a dark mat or cloth.
fn table_material(rng: &mut ChaCha8Rng) -> TableLook {
    let key: u64 = rng.random();
    match rng.random_range(0..4u32) {
        0 => {
            let base = [
                rng.random_range(0.55..0.7),
                rng.random_range(0.38..0.48),
                rng.random_range(0.22..0.3),
            ];
            TableLook::Wood {
                base,
                ring: [base[0] * 0.6, base[1] * 0.55, base[2] * 0.5],
                frequency: rng.random_range(60.0..140.0),
                key,
            }
        }
        1 => {
            let g = rng.random_range(0.75..0.92);
            TableLook::Laminate {
                base: [g, g, g * 0.98],
                key,
            }
        }
        2 => {
            let g = rng.random_range(0.15..0.3);
            TableLook::Mat {
                base: [g, g * 1.05, g * 1.1],
                blotch: [g * 0.7; 3],
                key,
            }
        }
        _ => {
            let c = [
                rng.random_range(0.3..0.6),
                rng.random_range(0.35..0.6),
                rng.random_range(0.3..0.6),
            ];
            TableLook::Cloth {
                base: c,
                thread: [c[0] * 0.8, c[1] * 0.8, c[2] * 0.8],
                period: 0.0015,
                key,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::labels::is_acyclic;

    pub(crate) fn small_config(kind: SceneKind) -> SceneConfig {
        let mut cfg = SceneConfig {
            kind,
            ..SceneConfig::default()
        };
        cfg.camera.intrinsics = Intrinsics::realsense_d435(160, 120);
        cfg.labels.min_visible_pixels = 8;
        cfg
    }

    #[test]
    fn scene_kinds_parse() {
        assert_eq!(
            "Stacking".parse::<SceneKind>().unwrap(),
            SceneKind::Stacking
        );
        assert!("pile".parse::<SceneKind>().is_err());
        for k in SceneKind::ALL {
            assert_eq!(k.name().parse::<SceneKind>().unwrap(), k);
        }
    }

    #[test]
    fn scenes_are_deterministic_and_rerender_from_their_state() {
        let cfg = small_config(SceneKind::Mixed);
        for i in 0..3 {
            let a = generate_scene(&cfg, 42, i).unwrap();
            let b = generate_scene(&cfg, 42, i).unwrap();
            assert_eq!(a.state, b.state);
            assert_eq!(a.frame, b.frame);
            let json = serde_json::to_string(&a.state).unwrap();
            let back: SceneState = serde_json::from_str(&json).unwrap();
            assert_eq!(back, a.state);
            assert_eq!(
                back.render().unwrap(),
                a.frame,
                "re-render from the JSON state"
            );
            assert_eq!(
                back.resimulate().unwrap(),
                a.state.poses().unwrap(),
                "re-simulate"
            );
        }
    }

    #[test]
    fn labels_are_consistent() {
        let (mut grasps, mut relations, mut hidden) = (0, 0, 0);
        for kind in [
            SceneKind::Cluttered,
            SceneKind::Stacking,
            SceneKind::Invisible,
            SceneKind::Single,
        ] {
            let cfg = small_config(kind);
            for i in 0..3 {
                let g = generate_scene(&cfg, 7, i).unwrap();
                let s = &g.state;
                assert_eq!(s.kind, kind);
                let n = s.objects.len();
                assert!(is_acyclic(n, &s.relations));
                let models = s.models();
                let placed = PlacedScene::new(&models, &s.poses().unwrap()).unwrap();
                for r in &s.relations {
                    assert!(placed.object_centre(r.child).z > placed.object_centre(r.parent).z);
                }
                for o in &s.objects {
                    if let Some(b) = o.visibility.bbox {
                        assert!(b.xmin >= 0.0 && b.ymin >= 0.0);
                        assert!(b.xmax <= 159.0 && b.ymax <= 119.0);
                        assert!(b.xmin <= b.xmax && b.ymin <= b.ymax);
                    }
                    assert!(o.visibility.visible_pixels <= o.visibility.footprint_pixels);
                }
                for gr in s.positive_grasps() {
                    assert!(gr.opening <= cfg.grasps.gripper.max_opening + 1e-6);
                    assert!(gr.width + 2.0 * cfg.grasps.gripper.clearance <= gr.opening + 1e-5);
                    assert_eq!(
                        crate::grasp::verify(&placed, gr, &cfg.grasps.gripper),
                        Verdict::Ok,
                        "{gr:?}"
                    );
                    assert!(s.objects[gr.object].visibility.annotated);
                }
                if kind == SceneKind::Invisible && s.kind_satisfied {
                    assert_eq!(s.objects[0].visibility.visible_pixels, 0);
                    assert!(!s.objects[0].visibility.annotated);
                    hidden += 1;
                }
                grasps += s.positive_grasps().count();
                relations += s.relations.len();
            }
        }
        // The checks above ran on real labels.
        assert!(
            grasps > 20 && relations > 3 && hidden > 0,
            "{grasps} {relations} {hidden}"
        );
    }

    #[test]
    fn bad_configs_are_rejected() {
        let cfg = SceneConfig {
            objects: (3, 2),
            ..SceneConfig::default()
        };
        assert!(generate_scene(&cfg, 1, 0).is_err());
        let mut cfg = SceneConfig::default();
        cfg.grasps.gripper.max_opening = f32::NAN;
        assert!(cfg.validate().is_err());
    }

    #[test]
    fn class_names_are_validated() {
        assert_eq!(
            class_indices(&["box", " Cup ", "mobile phone"]).unwrap(),
            [0, 17, 7]
        );
        let e = class_indices(&["box", "spoon"]).unwrap_err().to_string();
        assert!(
            e.contains("\"spoon\"") && e.contains("wrist developer"),
            "{e}"
        );
        let e = class_indices(&["cup", "CUP"]).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        assert!(class_indices::<&str>(&[]).is_err());
        let with = |kind, classes: Vec<usize>| SceneConfig {
            kind,
            classes: Some(classes),
            ..SceneConfig::default()
        };
        assert!(with(SceneKind::Cluttered, vec![]).validate().is_err());
        assert!(with(SceneKind::Cluttered, vec![31]).validate().is_err());
        assert!(with(SceneKind::Cluttered, vec![3, 3]).validate().is_err());
        // Without a cover (towel, paper, notebook, box) nothing can be hidden.
        let no_cover = class_indices(&["apple", "cup", "banana"]).unwrap();
        assert!(
            with(SceneKind::Cluttered, no_cover.clone())
                .validate()
                .is_ok()
        );
        assert!(
            with(SceneKind::Stacking, no_cover.clone())
                .validate()
                .is_ok()
        );
        for kind in [SceneKind::Invisible, SceneKind::Mixed] {
            let e = with(kind, no_cover.clone())
                .validate()
                .unwrap_err()
                .to_string();
            assert!(e.contains("cover") && e.contains("towel"), "{e}");
        }
        let mut mixed = with(SceneKind::Mixed, no_cover);
        mixed.mixed_weights = [1.0, 1.0, 0.0];
        assert!(mixed.validate().is_ok(), "no invisible scenes drawn");
        // The subset travels through synth.json; a config without it still reads.
        let json = serde_json::to_string(&SceneConfig::default()).unwrap();
        assert!(!json.contains("classes"));
        let back: SceneConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, SceneConfig::default());
    }

    #[test]
    fn scenes_draw_only_the_listed_classes() {
        let names = ["box", "apple", "cup", "banana", "tape"];
        let allowed = class_indices(&names).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for kind in [
            SceneKind::Mixed,
            SceneKind::Invisible,
            SceneKind::Stacking,
            SceneKind::Single,
        ] {
            let mut cfg = small_config(kind);
            cfg.classes = Some(allowed.clone());
            for i in 0..4 {
                let g = generate_scene(&cfg, 3, i).unwrap();
                for o in &g.state.objects {
                    assert!(names.contains(&o.class_name.as_str()), "{}", o.class_name);
                    assert!(allowed.contains(&o.model.class));
                    seen.insert(o.model.class);
                }
                // Piles do not repeat a class while the list has unused ones (an
                // invisible scene draws its cover and hidden object apart).
                if g.state.kind != SceneKind::Invisible {
                    let mut classes: Vec<usize> =
                        g.state.objects.iter().map(|o| o.model.class).collect();
                    classes.sort_unstable();
                    classes.dedup();
                    assert_eq!(classes.len(), g.state.objects.len().min(names.len()));
                }
            }
        }
        assert!(seen.len() >= 4, "{seen:?}");
        // More objects than classes: classes repeat, still from the list.
        let mut cfg = small_config(SceneKind::Cluttered);
        cfg.classes = Some(class_indices(&["apple", "cup"]).unwrap());
        cfg.objects = (4, 4);
        let g = generate_scene(&cfg, 3, 0).unwrap();
        assert_eq!(g.state.objects.len(), 4);
        assert!(
            g.state
                .objects
                .iter()
                .all(|o| allowed.contains(&o.model.class))
        );
    }

    #[test]
    fn listing_every_class_in_order_is_the_default() {
        let mut all = small_config(SceneKind::Mixed);
        all.classes = Some((0..VMRD_CLASSES.len()).collect());
        let default = small_config(SceneKind::Mixed);
        for i in 0..3 {
            let a = generate_scene(&all, 11, i).unwrap();
            let b = generate_scene(&default, 11, i).unwrap();
            assert_eq!(a.state, b.state);
        }
        let mut single = small_config(SceneKind::Single);
        let b = generate_scene(&single, 11, 5).unwrap();
        single.classes = Some((0..VMRD_CLASSES.len()).collect());
        assert_eq!(generate_scene(&single, 11, 5).unwrap().state, b.state);
    }
}
