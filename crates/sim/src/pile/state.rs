//! The stored world state of a pile ([`PileState`], the `World/ID.json` files), what
//! generating a pile gives ([`GeneratedPile`]), and rendering or simulating a stored pile
//! again.

use super::PileKind;
use crate::SimError;
use crate::camera::{Camera, CameraRecord};
use crate::grasp::{Grasp3d, Verdict};
use crate::labels::{LiesOn, Visibility};
use crate::library::ObjectModel;
use crate::placed::PlacedPile;
use crate::render::{Frame, Lighting, RenderInput, SensorConfig, render};
use crate::rng::PixelNoise;
use crate::shapes::PoseRecord;
use crate::texture::TableLook;
use crate::world::{PhysicsConfig, PileWorld};
use rapier3d::math::Pose3;
use serde::{Deserialize, Serialize};

/// The full world state of one pile, enough to render it again or simulate it again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileState {
    /// Version of this layout.
    pub format_version: u32,
    /// Run seed.
    pub seed: u64,
    /// Pile index within the run (0-based). Stored as `scene_index`, the key of the data
    /// sets written so far.
    #[serde(rename = "scene_index")]
    pub pile_index: u64,
    /// Which try produced this pile (0-based).
    pub attempt: u32,
    /// The kind of this pile (never `mixed`).
    pub kind: PileKind,
    /// Whether physics came to rest within the step budget.
    pub settled: bool,
    /// Physics steps taken.
    pub settle_steps: u32,
    /// Whether the pile meets its kind (stacking: some object lies on another;
    /// invisible: the target is fully hidden; single: the object has a kept grasp;
    /// cluttered: always).
    pub kind_satisfied: bool,
    /// For invisible piles, the hidden target (object index).
    pub target: Option<usize>,
    /// The physical object shown, for object-wise splits (single-object piles).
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
    pub relations: Vec<LiesOn>,
    /// Grasps in the world: kept ones (`verdict` ok) and sampled negatives.
    pub grasps: Vec<Grasp3d>,
}

/// One object of a [`PileState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    /// Annotation id (VMRD `<index>`): the object's position in the pile plus one.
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

/// A generated pile: its world state and the rendered frame.
pub struct GeneratedPile {
    /// World state and labels.
    pub state: PileState,
    /// The rendered RGB-D frame.
    pub frame: Frame,
}

/// Current layout version of [`PileState`].
pub const PILE_FORMAT_VERSION: u32 = 1;

/// Pixel-noise streams of a rendered pile (the `stream` of [`PixelNoise`]).
const NOISE_RGB: u64 = 1;
const NOISE_DEPTH: u64 = 2;

impl PileState {
    /// The camera.
    pub fn camera(&self) -> Result<Camera, SimError> {
        self.camera.camera()
    }

    /// Object models, in pile order.
    pub fn models(&self) -> Vec<ObjectModel> {
        self.objects.iter().map(|o| o.model.clone()).collect()
    }

    /// Settled poses, in pile order.
    pub fn poses(&self) -> Result<Vec<Pose3>, SimError> {
        self.objects.iter().map(|o| o.pose.to_pose()).collect()
    }

    /// Checks a state read from a file.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.format_version != PILE_FORMAT_VERSION {
            return Err(SimError::invalid(format!(
                "pile format version {} (this build reads {PILE_FORMAT_VERSION})",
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
        let placed = PlacedPile::new(&models, &self.poses()?)?;
        self.render_placed(&placed, &self.camera()?)
    }

    pub(super) fn render_placed(
        &self,
        placed: &PlacedPile,
        camera: &Camera,
    ) -> Result<Frame, SimError> {
        let input = RenderInput {
            camera,
            lighting: &self.lighting,
            table: &self.table,
            sensor: &self.sensor,
            rgb_noise: PixelNoise::new(self.seed, self.pile_index, self.attempt, NOISE_RGB),
            depth_noise: PixelNoise::new(self.seed, self.pile_index, self.attempt, NOISE_DEPTH),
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
