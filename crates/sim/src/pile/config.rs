//! What decides how piles look: the kind of pile ([`PileKind`]), every setting
//! ([`PileConfig`]) and the class lists piles draw from ([`class_indices`],
//! [`COVER_CLASSES`], [`HIDEABLE_CLASSES`]).

use crate::SimError;
use crate::camera::CameraConfig;
use crate::grasp::GraspConfig;
use crate::labels::LabelConfig;
use crate::render::SensorConfig;
use crate::world::PhysicsConfig;
use mtgrasp_data::{VMRD_CLASSES, class_index};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// What kind of pile to make (the paper's scene kinds, plus single objects and a mix).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PileKind {
    /// Objects spread out on the table, little overlap (the paper's CS scenes).
    Cluttered,
    /// Objects dropped onto each other, 2-5 levels (SS).
    Stacking,
    /// A chosen target fully covered by another object (IS).
    Invisible,
    /// One object (Cornell-like).
    Single,
    /// Each pile draws one of cluttered / stacking / invisible.
    Mixed,
}

impl PileKind {
    /// All kinds, in the order of their names.
    pub const ALL: [PileKind; 5] = [
        PileKind::Cluttered,
        PileKind::Stacking,
        PileKind::Invisible,
        PileKind::Single,
        PileKind::Mixed,
    ];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            PileKind::Cluttered => "cluttered",
            PileKind::Stacking => "stacking",
            PileKind::Invisible => "invisible",
            PileKind::Single => "single",
            PileKind::Mixed => "mixed",
        }
    }
}

impl fmt::Display for PileKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for PileKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let key = s.trim().to_lowercase();
        PileKind::ALL
            .into_iter()
            .find(|k| k.name() == key)
            .ok_or_else(|| {
                format!("unknown pile kind {s:?} (cluttered, stacking, invisible, single, mixed)")
            })
    }
}

/// Everything that decides how piles look.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileConfig {
    /// The kind of pile.
    pub kind: PileKind,
    /// Objects per pile, inclusive range (single piles always have one).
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
    /// Tries per pile when it does not settle or does not meet its kind (target not
    /// hidden, no stack); the last try is kept and flagged.
    pub max_attempts: u32,
    /// Weights of cluttered, stacking and invisible in mixed piles.
    pub mixed_weights: [f32; 3],
    /// Images showing the same physical object in single-object piles (Cornell has a few
    /// images per object, which object-wise splits rely on); 1 = a new object every pile.
    pub images_per_object: u32,
    /// The classes objects are drawn from, as indices into [`VMRD_CLASSES`] (see
    /// [`class_indices`] to build it from names); `None` (the default) draws from all 31.
    /// A pile never repeats a class while the list has unused ones. Invisible piles (and
    /// mixed piles, which include them) hide one of [`HIDEABLE_CLASSES`] under one of
    /// [`COVER_CLASSES`], so the list must hold one of each for them. Data sets keep the
    /// 31-class VMRD list either way; the other classes simply never occur.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classes: Option<Vec<usize>>,
}

impl Default for PileConfig {
    fn default() -> Self {
        Self {
            kind: PileKind::Mixed,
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

impl PileConfig {
    /// Checks every setting.
    pub fn validate(&self) -> Result<(), SimError> {
        let (lo, hi) = self.objects;
        if lo == 0 || hi < lo || hi > 20 {
            return Err(SimError::invalid(format!(
                "objects per pile {lo}-{hi}: need 1 <= min <= max <= 20"
            )));
        }
        if self.kind == PileKind::Invisible && hi < 2 {
            return Err(SimError::invalid("invisible piles need at least 2 objects"));
        }
        if self.max_attempts == 0 || self.max_attempts > 100 {
            return Err(SimError::invalid("attempts per pile must be within 1..100"));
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

impl PileConfig {
    /// The classes objects are drawn from: [`PileConfig::classes`], or every VMRD class.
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
            PileKind::Invisible => true,
            PileKind::Mixed => self.mixed_weights[2] > 0.0,
            _ => false,
        };
        if hides {
            let has = |names: &[&str]| !classes_in_pool(names, list).is_empty();
            if !has(&COVER_CLASSES) || !has(&HIDEABLE_CLASSES) {
                return Err(SimError::invalid(format!(
                    "{} piles hide a small object under a cover: the class list needs one of \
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
/// [`PileConfig::classes`]. Errors on an empty list, an unknown name (listing the VMRD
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

/// Classes that can cover another object in invisible piles.
pub const COVER_CLASSES: [&str; 4] = ["towel", "paper", "notebook", "box"];
/// Classes small and flat enough to be hidden under a cover in invisible piles.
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
pub(super) fn classes_in_pool(names: &[&str], pool: &[usize]) -> Vec<usize> {
    names
        .iter()
        .filter_map(|n| class_index(&VMRD_CLASSES, n))
        .filter(|c| pool.contains(c))
        .collect()
}
