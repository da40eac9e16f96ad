//! A settled pile's parts in world coordinates, ready for rendering and queries.

use crate::SimError;
use crate::library::ObjectModel;
use crate::shapes::{Solid, mapped_aabb};
use rapier3d::math::{Mat3, Pose3, Vec3};
use rapier3d::parry::shape::SharedShape;

/// One convex part of one object, placed in the world.
pub struct PlacedPart {
    /// Index of the object in the pile.
    pub object: usize,
    /// The analytic solid (part frame).
    pub solid: Solid,
    /// The parry shape (part frame), for collision queries.
    pub shape: SharedShape,
    /// Part-to-world pose.
    pub pose: Pose3,
    /// World-from-part rotation.
    pub rot: Mat3,
    /// Part-from-world rotation.
    pub inv_rot: Mat3,
    /// Material index in the object's model.
    pub material: u8,
    /// World bounding box `(min, max)`, metres.
    pub aabb: (Vec3, Vec3),
}

impl PlacedPart {
    /// The world point `p` in the part frame.
    #[inline]
    pub fn to_local(&self, p: Vec3) -> Vec3 {
        self.inv_rot * (p - self.pose.translation)
    }

    /// First hit of a world ray with this part: `(t, world normal)`.
    #[inline]
    pub fn ray(&self, o: Vec3, d: Vec3, max_t: f32) -> Option<(f32, Vec3)> {
        let lo = self.to_local(o);
        let ld = self.inv_rot * d;
        let t = self.solid.ray_entry(lo, ld, max_t)?;
        Some((t, self.rot * self.solid.normal_at(lo + ld * t)))
    }
}

/// All parts of a pile's objects at their poses.
pub struct PlacedPile<'a> {
    /// The objects.
    pub models: &'a [ObjectModel],
    /// Object-to-world poses.
    pub poses: Vec<Pose3>,
    /// Parts of all objects, grouped by object in order.
    pub parts: Vec<PlacedPart>,
    /// For each object, the range of its parts in [`PlacedPile::parts`].
    pub part_ranges: Vec<std::ops::Range<usize>>,
}

impl<'a> PlacedPile<'a> {
    /// Places every part of every model.
    pub fn new(models: &'a [ObjectModel], poses: &[Pose3]) -> Result<Self, SimError> {
        if models.len() != poses.len() {
            return Err(SimError::invalid("one pose per object is needed"));
        }
        let mut parts = Vec::new();
        let mut part_ranges = Vec::with_capacity(models.len());
        for (object, (model, pose)) in models.iter().zip(poses).enumerate() {
            let start = parts.len();
            for part in &model.parts {
                let solid = part.primitive.prepare()?;
                let shape = part.primitive.shared_shape()?;
                let world = *pose * part.pose.to_pose()?;
                let rot = Mat3::from_quat(world.rotation);
                let (lo, hi) = mapped_aabb(solid.local_aabb(), |c| world.transform_point(c));
                parts.push(PlacedPart {
                    object,
                    solid,
                    shape,
                    pose: world,
                    rot,
                    inv_rot: rot.transpose(),
                    material: part.material,
                    aabb: (lo, hi),
                });
            }
            part_ranges.push(start..parts.len());
        }
        Ok(Self {
            models,
            poses: poses.to_vec(),
            parts,
            part_ranges,
        })
    }

    /// The parts of object `object`.
    pub fn object_parts(&self, object: usize) -> &[PlacedPart] {
        &self.parts[self.part_ranges[object].clone()]
    }

    /// World bounding box of an object.
    pub fn object_aabb(&self, object: usize) -> (Vec3, Vec3) {
        self.object_parts(object).iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(p.aabb.0), hi.max(p.aabb.1)),
        )
    }

    /// First hit of a world ray with object `object`: `(t, world normal)`.
    pub fn ray_object(&self, object: usize, o: Vec3, d: Vec3, max_t: f32) -> Option<(f32, Vec3)> {
        let mut best: Option<(f32, Vec3)> = None;
        for p in self.object_parts(object) {
            let lim = best.map_or(max_t, |b| b.0);
            if let Some(hit) = p.ray(o, d, lim)
                && best.is_none_or(|b| hit.0 < b.0)
            {
                best = Some(hit);
            }
        }
        best
    }

    /// Centre of mass of an object in the world (uniform density over its parts), metres.
    pub fn object_centre(&self, object: usize) -> Vec3 {
        let mut acc = Vec3::ZERO;
        let mut total = 0.0;
        for p in self.object_parts(object) {
            let mp = p.shape.mass_properties(1.0);
            let m = mp.mass();
            if m.is_finite() && m > 0.0 {
                acc += p.pose.transform_point(mp.local_com) * m;
                total += m;
            }
        }
        if total > 0.0 {
            acc / total
        } else {
            self.poses[object].translation
        }
    }

    /// Highest point of all objects, metres (0 for an empty table).
    pub fn top(&self) -> f32 {
        self.parts.iter().fold(0.0f32, |m, p| m.max(p.aabb.1.z))
    }
}
