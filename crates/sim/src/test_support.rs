//! Hand-made objects shared by the unit tests of several modules.

use crate::library::{ObjectModel, Part};
use crate::shapes::{PoseRecord, Primitive};
use crate::texture::Material;

/// A one-part box of class 0 with these half extents (metres) and this material, centred
/// on its frame; density 500 kg/m^3, friction 0.5.
pub(crate) fn block_with(half_extents: [f32; 3], material: Material) -> ObjectModel {
    ObjectModel {
        class: 0,
        parts: vec![Part {
            primitive: Primitive::Cuboid { half_extents },
            pose: PoseRecord::IDENTITY,
            material: 0,
        }],
        materials: vec![material],
        density: 500.0,
        friction: 0.5,
    }
}

/// A grey matte [`block_with`] of half extents `hx`, `hy`, `hz` (metres).
pub(crate) fn block(hx: f32, hy: f32, hz: f32) -> ObjectModel {
    block_with([hx, hy, hz], Material::matte([0.5; 3], 1))
}
