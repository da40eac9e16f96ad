//! Hand-made objects shared by the unit tests of several modules, and (feature `testing`)
//! by the tests of the crates above.

use crate::library::{ObjectModel, Part};
use crate::shapes::{PoseRecord, Primitive};
use crate::texture::Material;

/// A one-part box of class 0 with these half extents (metres) and this material, centred
/// on its frame; density 500 kg/m^3, friction 0.5.
pub fn block_with(half_extents: [f32; 3], material: Material) -> ObjectModel {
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
pub fn block(hx: f32, hy: f32, hz: f32) -> ObjectModel {
    block_with([hx, hy, hz], Material::matte([0.5; 3], 1))
}

/// The notebook of the library's generator at a fixed seed (wider than a 75 mm gripper).
pub fn notebook() -> ObjectModel {
    use mtgrasp_data::{VMRD_CLASSES, class_index};
    let c = class_index(&VMRD_CLASSES, "notebook").unwrap();
    crate::library::generate(c, &mut crate::rng::pile_rng(3, 0, 0, 0)).unwrap()
}
