//! Flat and boxy objects, the covers of invisible piles among them: box, notebook, paper,
//! towel, card, wallet.
//!
//! Each family builds its object in its natural resting pose (see [`super`]) and returns
//! its [`PhysicalProperties`].

use super::PhysicalProperties;
use super::builder::{BRIGHT, Builder, DARK, WHITE, pick, range};
use crate::texture::{Material, Pattern, mix};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::Vec3;

pub(super) fn box_(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.06, 0.18);
    let w = range(rng, 0.04, 0.12).min(l);
    let h = range(rng, 0.025, 0.09);
    let k = b.key();
    let m = if rng.random_bool(0.5) {
        let kraft = pick(rng, &[[0.62, 0.46, 0.3], [0.7, 0.55, 0.38]]);
        Material::matte(kraft, k)
            .mottled(0.08)
            .with(Pattern::Noise {
                colour: [0.5, 0.36, 0.22],
                frequency: 60.0,
                amount: 0.3,
            })
    } else {
        let c0 = pick(rng, &BRIGHT);
        let colours = vec![pick(rng, &BRIGHT), WHITE, pick(rng, &BRIGHT)];
        Material::matte(c0, k)
            .glossy(0.2, 20.0)
            .with(Pattern::Print {
                colours,
                block: range(rng, 0.015, 0.04),
                ink: [0.05, 0.05, 0.05],
            })
    };
    let m = b.material(m);
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, h) * 0.5, Quat::IDENTITY, m);
    PhysicalProperties {
        density_kg_m3: range(rng, 150.0, 400.0),
        friction: 0.6,
    }
}

pub(super) fn notebook(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.12, 0.22);
    let w = range(rng, 0.07, 0.16);
    let t = range(rng, 0.006, 0.02);
    let cover = pick(
        rng,
        &[BRIGHT[0], BRIGHT[1], BRIGHT[2], BRIGHT[5], DARK[0], DARK[2]],
    );
    let k = b.key();
    let m = b.material(
        Material::matte(cover, k)
            .mottled(0.05)
            .with(Pattern::Faces {
                axis: 2,
                top: None,
                sides: Some([0.93, 0.92, 0.86]),
            }),
    );
    let k = b.key();
    let spine = b.material(Material::matte(pick(rng, &DARK), k));
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, t) * 0.5, Quat::IDENTITY, m);
    b.cuboid(
        Vec3::new(-l * 0.5 + 0.006, 0.0, 0.0),
        Vec3::new(0.0065, w * 0.5 + 0.001, t * 0.5 + 0.0008),
        Quat::IDENTITY,
        spine,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 500.0, 800.0),
        friction: 0.6,
    }
}

pub(super) fn paper(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.08, 0.21);
    let w = range(rng, 0.06, 0.15).min(l);
    let k = b.key();
    let sheet = pick(rng, &[WHITE, [0.95, 0.93, 0.8], [0.85, 0.9, 0.95]]);
    let m = if rng.random_bool(0.5) {
        Material::matte(sheet, k)
            .mottled(0.02)
            .with(Pattern::Ruled {
                colour: [0.4, 0.5, 0.8],
                axis: 1,
                period: range(rng, 0.006, 0.009),
            })
    } else {
        Material::matte(sheet, k).mottled(0.02).with(Pattern::Band {
            colour: sheet,
            axis: 0,
            from: -l * 0.4,
            to: l * 0.4,
            ink: Some([0.15, 0.15, 0.15]),
        })
    };
    let m = b.material(m);
    b.cuboid(
        Vec3::ZERO,
        Vec3::new(l * 0.5, w * 0.5, 0.001),
        Quat::IDENTITY,
        m,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 700.0, 900.0),
        friction: 0.6,
    }
}

pub(super) fn towel(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.12, 0.24);
    let w = range(rng, 0.07, 0.18);
    let t = range(rng, 0.012, 0.035);
    let col = pick(
        rng,
        &[
            WHITE,
            [0.9, 0.6, 0.7],
            [0.5, 0.7, 0.9],
            [0.95, 0.85, 0.4],
            [0.6, 0.8, 0.6],
        ],
    );
    let k = b.key();
    let m = b.material(Material::matte(col, k).mottled(0.06).with(Pattern::Weave {
        colour: mix(col, [0.2; 3], 0.35),
        period: range(rng, 0.0007, 0.0012),
    }));
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, t) * 0.5, Quat::IDENTITY, m);
    PhysicalProperties {
        density_kg_m3: range(rng, 150.0, 300.0),
        friction: 0.9,
    }
}

pub(super) fn card(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let k = b.key();
    let c0 = pick(rng, &BRIGHT);
    let m = b.material(
        Material::matte(c0, k)
            .glossy(0.5, 40.0)
            .with(Pattern::Print {
                colours: vec![pick(rng, &BRIGHT), WHITE, [0.85, 0.7, 0.3]],
                block: range(rng, 0.012, 0.03),
                ink: [0.05, 0.05, 0.05],
            }),
    );
    // ISO/IEC 7810 ID-1 card; physics thickness 2 mm (a real card is 0.76 mm) so that the
    // solver keeps it stable.
    b.cuboid(
        Vec3::ZERO,
        Vec3::new(0.0428, 0.027, 0.001),
        Quat::IDENTITY,
        m,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 1200.0, 1400.0),
        friction: 0.5,
    }
}

pub(super) fn wallet(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.09, 0.12);
    let w = range(rng, 0.07, 0.1);
    let t = range(rng, 0.01, 0.02);
    let col = pick(rng, &[[0.35, 0.2, 0.1], DARK[0], [0.5, 0.3, 0.15], DARK[3]]);
    let k = b.key();
    let m = b.material(
        Material::matte(col, k)
            .glossy(0.2, 15.0)
            .mottled(0.08)
            .with(Pattern::Noise {
                colour: mix(col, [0.0; 3], 0.4),
                frequency: 300.0,
                amount: 0.3,
            }),
    );
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, t) * 0.5, Quat::IDENTITY, m);
    PhysicalProperties {
        density_kg_m3: range(rng, 400.0, 700.0),
        friction: 0.7,
    }
}
