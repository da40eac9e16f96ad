//! The object library: one procedural family per VMRD class.
//!
//! Each family draws an object from per-class size ranges (metres, close to the real
//! objects) and a per-class colour/texture family, built from convex primitives
//! ([`crate::shapes::Primitive`]) placed in the object's frame. The object frame is the
//! object's *natural resting pose*: `z` up, origin near the middle, lowest point near
//! `z = -height / 2` (a cup stands, a bottle lies on its side, a book lies flat).
//!
//! This file holds the object model ([`ObjectModel`]), what a family returns
//! ([`PhysicalProperties`]) and the family registry ([`generate`], class name to family).
//! The families themselves live in one file per group:
//! - `flat.rs`: box, notebook, paper, towel, card, wallet (the covers of invisible piles);
//! - `food.rs`: banana, apple;
//! - `containers.rs`: bottle, cup, cans, tape, toothpaste;
//! - `tools.rs`: screwdriver, knife, wrench, pliers, stapler;
//! - `electronics.rs`: mobile phone, mouse, remote controller, charger, headset, shaver,
//!   watch;
//! - `personal.rs`: pen, toothbrush, glasses, umbrella, badminton, wrist developer;
//!
//! and `builder.rs` has the `Builder` they build with (one method per primitive shape)
//! with the shared palettes.

mod builder;
mod containers;
mod electronics;
mod flat;
mod food;
mod personal;
mod tools;

use crate::SimError;
use crate::shapes::{PoseRecord, Primitive, mapped_aabb};
use crate::texture::Material;
use builder::Builder;
use containers::{bottle, can, cup, tape, toothpaste};
use electronics::{charger, headset, mouse, phone, remote, shaver, watch};
use flat::{box_, card, notebook, paper, towel, wallet};
use food::{apple, banana};
use mtgrasp_data::VMRD_CLASSES;
use personal::{glasses, pen, shuttlecock, toothbrush, umbrella, wrist_developer};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Vec3;
use serde::{Deserialize, Serialize};
use tools::{knife, pliers, screwdriver, stapler, wrench};

/// The physical properties a family gives its object (stored in [`ObjectModel::density`]
/// and [`ObjectModel::friction`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicalProperties {
    /// Density, kg/m^3 (the object's mass is its parts' volume times this).
    pub density_kg_m3: f32,
    /// Coulomb friction coefficient of the surface (dimensionless).
    pub friction: f32,
}

/// One convex piece of an object, placed in the object frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// The solid.
    pub primitive: Primitive,
    /// Pose of the part in the object frame.
    pub pose: PoseRecord,
    /// Index into [`ObjectModel::materials`].
    pub material: u8,
}

/// A generated object: its parts, looks and physical properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectModel {
    /// VMRD class index ([`mtgrasp_data::VMRD_CLASSES`]).
    pub class: usize,
    /// Convex parts in the object frame.
    pub parts: Vec<Part>,
    /// Materials referenced by the parts.
    pub materials: Vec<Material>,
    /// Density, kg/m^3.
    pub density: f32,
    /// Friction coefficient of the surface.
    pub friction: f32,
}

impl ObjectModel {
    /// The class name.
    pub fn class_name(&self) -> &'static str {
        VMRD_CLASSES[self.class]
    }

    /// Checks the model (class index, parts, material references, physical values).
    pub fn validate(&self) -> Result<(), SimError> {
        if self.class >= VMRD_CLASSES.len() {
            return Err(SimError::invalid(format!(
                "unknown class index {}",
                self.class
            )));
        }
        if self.parts.is_empty() || self.parts.len() > 64 {
            return Err(SimError::invalid("an object needs 1..64 parts"));
        }
        for p in &self.parts {
            p.primitive.prepare()?;
            p.pose.to_pose()?;
            if p.material as usize >= self.materials.len() {
                return Err(SimError::invalid(format!(
                    "part material {} out of {} materials",
                    p.material,
                    self.materials.len()
                )));
            }
        }
        if !(self.density.is_finite() && self.density > 1.0 && self.density < 30_000.0) {
            return Err(SimError::invalid(format!("bad density {}", self.density)));
        }
        if !(self.friction.is_finite() && (0.0..=5.0).contains(&self.friction)) {
            return Err(SimError::invalid(format!("bad friction {}", self.friction)));
        }
        Ok(())
    }

    /// The object-frame bounding box `(min, max)` of all parts, metres.
    pub fn local_aabb(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::MAX);
        let mut hi = Vec3::splat(f32::MIN);
        for part in &self.parts {
            let (Ok(solid), Ok(pose)) = (part.primitive.prepare(), part.pose.to_pose()) else {
                continue;
            };
            let (part_lo, part_hi) = mapped_aabb(solid.local_aabb(), |c| pose.transform_point(c));
            lo = lo.min(part_lo);
            hi = hi.max(part_hi);
        }
        (lo, hi)
    }

    /// Radius of the smallest sphere about the frame origin enclosing the bounding box.
    pub fn bounding_radius(&self) -> f32 {
        let (lo, hi) = self.local_aabb();
        lo.abs().max(hi.abs()).length()
    }
}

/// Generates an object of class `class` (VMRD index): the registry of the 31 families.
pub fn generate(class: usize, rng: &mut ChaCha8Rng) -> Result<ObjectModel, SimError> {
    let mut b = Builder::new(rng.random());
    let physical = match VMRD_CLASSES.get(class) {
        None => return Err(SimError::invalid(format!("unknown class index {class}"))),
        Some(&name) => match name {
            "box" => box_(&mut b, rng),
            "banana" => banana(&mut b, rng),
            "notebook" => notebook(&mut b, rng),
            "screwdriver" => screwdriver(&mut b, rng),
            "toothpaste" => toothpaste(&mut b, rng),
            "apple" => apple(&mut b, rng),
            "stapler" => stapler(&mut b, rng),
            "mobile phone" => phone(&mut b, rng),
            "bottle" => bottle(&mut b, rng),
            "pen" => pen(&mut b, rng),
            "mouse" => mouse(&mut b, rng),
            "umbrella" => umbrella(&mut b, rng),
            "remote controller" => remote(&mut b, rng),
            "cans" => can(&mut b, rng),
            "tape" => tape(&mut b, rng),
            "knife" => knife(&mut b, rng),
            "wrench" => wrench(&mut b, rng),
            "cup" => cup(&mut b, rng),
            "charger" => charger(&mut b, rng),
            "badminton" => shuttlecock(&mut b, rng),
            "wallet" => wallet(&mut b, rng),
            "wrist developer" => wrist_developer(&mut b, rng),
            "glasses" => glasses(&mut b, rng),
            "pliers" => pliers(&mut b, rng),
            "headset" => headset(&mut b, rng),
            "toothbrush" => toothbrush(&mut b, rng),
            "card" => card(&mut b, rng),
            "paper" => paper(&mut b, rng),
            "towel" => towel(&mut b, rng),
            "shaver" => shaver(&mut b, rng),
            "watch" => watch(&mut b, rng),
            other => return Err(SimError::invalid(format!("no family for class {other}"))),
        },
    };
    let mut model = ObjectModel {
        class,
        parts: b.parts,
        materials: b.materials,
        density: physical.density_kg_m3,
        friction: physical.friction,
    };
    // Centre the object so that its bounding box is symmetric about the origin.
    let (lo, hi) = model.local_aabb();
    let c = (lo + hi) * 0.5;
    for p in &mut model.parts {
        for (t, ci) in p.pose.translation.iter_mut().zip(c.to_array()) {
            *t -= ci;
        }
    }
    model.validate()?;
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::pile_rng;

    #[test]
    fn every_class_generates_valid_objects_of_plausible_size() {
        for class in 0..VMRD_CLASSES.len() {
            for k in 0..8 {
                let mut rng = pile_rng(11, class as u64, k, 0);
                let m = generate(class, &mut rng).unwrap();
                m.validate().unwrap();
                let (lo, hi) = m.local_aabb();
                let size = hi - lo;
                let longest = size.max_element();
                assert!(
                    (0.03..0.35).contains(&longest),
                    "{}: longest side {longest}",
                    m.class_name()
                );
                assert!(size.min_element() > 0.0015, "{}: {size:?}", m.class_name());
                // centred
                assert!(((lo + hi) * 0.5).length() < 1e-4);
                // physics shapes build
                for p in &m.parts {
                    p.primitive.shared_shape().unwrap();
                }
            }
        }
    }

    #[test]
    fn generation_is_deterministic() {
        let a = generate(17, &mut pile_rng(1, 2, 0, 0)).unwrap();
        let b = generate(17, &mut pile_rng(1, 2, 0, 0)).unwrap();
        assert_eq!(a, b);
        assert!(generate(31, &mut pile_rng(1, 2, 0, 0)).is_err());
    }
}
