//! Fruit: banana, apple.
//!
//! Each family builds its object in its natural resting pose (see [`super`]) and returns
//! its [`PhysicalProperties`].

use super::PhysicalProperties;
use super::builder::{Builder, pick, range};
use crate::texture::{Material, Pattern};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Vec3;
use std::f32::consts::FRAC_PI_2;

pub(super) fn banana(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let radius = range(rng, 0.10, 0.14);
    let length = range(rng, 0.15, 0.21);
    let tube = range(rng, 0.015, 0.019);
    let span = length / radius;
    let skin = if rng.random_bool(0.8) {
        pick(rng, &[[0.92, 0.8, 0.18], [0.95, 0.85, 0.3]])
    } else {
        [0.6, 0.75, 0.2]
    };
    let k = b.key();
    let m = b.material(
        Material::matte(skin, k)
            .glossy(0.15, 12.0)
            .mottled(0.06)
            .with(Pattern::Speckles {
                colour: [0.35, 0.22, 0.08],
                frequency: range(rng, 150.0, 300.0),
                density: range(rng, 0.03, 0.2),
            }),
    );
    let k = b.key();
    let tip = b.material(Material::matte([0.25, 0.18, 0.08], k));
    let a0 = -FRAC_PI_2 - span / 2.0;
    b.arc(
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        radius,
        a0,
        a0 + span,
        6,
        tube * 0.55,
        tube,
        m,
    );
    let end = |a: f32| Vec3::new(a.cos(), a.sin(), 0.0) * radius;
    b.ball(end(a0), tube * 0.45, tip);
    b.ball(end(a0 + span), tube * 0.5, tip);
    PhysicalProperties {
        density_kg_m3: range(rng, 900.0, 1000.0),
        friction: 0.7,
    }
}

pub(super) fn apple(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.033, 0.045);
    let red = rng.random_bool(0.7);
    let skin = if red {
        pick(rng, &[[0.75, 0.1, 0.1], [0.65, 0.12, 0.15]])
    } else {
        pick(rng, &[[0.55, 0.75, 0.2], [0.8, 0.75, 0.25]])
    };
    let k = b.key();
    let m = b.material(
        Material::matte(skin, k)
            .glossy(0.45, 30.0)
            .with(Pattern::Noise {
                colour: if red {
                    [0.9, 0.65, 0.2]
                } else {
                    [0.7, 0.6, 0.15]
                },
                frequency: 90.0,
                amount: 0.35,
            }),
    );
    let k = b.key();
    let stem = b.material(Material::matte([0.3, 0.2, 0.1], k));
    b.ball(Vec3::ZERO, r, m);
    b.cylinder(
        Vec3::new(0.0, 0.0, r * 0.9),
        Vec3::new(0.002, 0.0, r + 0.012),
        0.0022,
        stem,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 750.0, 850.0),
        friction: 0.7,
    }
}
