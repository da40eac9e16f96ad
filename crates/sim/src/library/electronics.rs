//! Electronics: mobile phone, mouse, remote controller, charger, headset, shaver, watch.
//!
//! Each family builds its object in its natural resting pose (see [`super`]) and returns
//! its [`PhysicalProperties`].

use super::PhysicalProperties;
use super::builder::{BRIGHT, Builder, DARK, METAL, WHITE, metal, pick, range};
use crate::texture::{Material, Pattern, mix};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::Vec3;
use std::f32::consts::{PI, TAU};

pub(super) fn phone(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.13, 0.16);
    let w = range(rng, 0.063, 0.078);
    let t = range(rng, 0.007, 0.0095);
    let back = pick(
        rng,
        &[
            DARK[0],
            WHITE,
            [0.8, 0.7, 0.5],
            BRIGHT[1],
            [0.7, 0.72, 0.75],
        ],
    );
    let k = b.key();
    let screen = [0.03, 0.03, 0.05];
    let m = b.material(
        Material::matte(back, k)
            .glossy(0.7, 60.0)
            .mottled(0.01)
            .with(Pattern::Faces {
                axis: 2,
                top: Some(screen),
                sides: Some([0.55, 0.56, 0.6]),
            }),
    );
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, t) * 0.5, Quat::IDENTITY, m);
    PhysicalProperties {
        density_kg_m3: range(rng, 2000.0, 2600.0),
        friction: 0.5,
    }
}

pub(super) fn mouse(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let a = range(rng, 0.05, 0.06);
    let bb = range(rng, 0.028, 0.034);
    let c = range(rng, 0.03, 0.038);
    let col = pick(rng, &[DARK[0], DARK[1], WHITE, [0.6, 0.6, 0.62]]);
    let k = b.key();
    let m = b.material(
        Material::matte(col, k)
            .glossy(0.35, 25.0)
            .with(Pattern::Band {
                colour: mix(col, [0.0; 3], 0.6),
                axis: 1,
                from: -0.0008,
                to: 0.0008,
                ink: None,
            }),
    );
    let mut pts = Vec::new();
    for i in 0..12 {
        let t = i as f32 / 12.0 * TAU;
        pts.push(Vec3::new(a * t.cos(), bb * t.sin(), -c * 0.5));
        for (e, s) in [(0.35f32, 0.95f32), (0.7, 0.75), (0.95, 0.35)] {
            // Egg shape: higher towards the back (negative x).
            let z = -c * 0.5 + c * e * (1.0 - 0.15 * t.cos());
            pts.push(Vec3::new(a * s * t.cos(), bb * s * t.sin(), z));
        }
    }
    b.hull(&pts, m);
    PhysicalProperties {
        density_kg_m3: range(rng, 300.0, 500.0),
        friction: 0.5,
    }
}

pub(super) fn remote(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.14, 0.2);
    let w = range(rng, 0.04, 0.055);
    let t = range(rng, 0.015, 0.025);
    let col = pick(rng, &[DARK[0], DARK[1], [0.75, 0.75, 0.78]]);
    let k = b.key();
    let m = b.material(
        Material::matte(col, k)
            .glossy(0.3, 25.0)
            .with(Pattern::Grid {
                colour: pick(rng, &[[0.55, 0.55, 0.58], BRIGHT[0], WHITE]),
                axis: 2,
                period: range(rng, 0.011, 0.016),
                radius: 0.3,
            }),
    );
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, t) * 0.5, Quat::IDENTITY, m);
    PhysicalProperties {
        density_kg_m3: range(rng, 400.0, 700.0),
        friction: 0.6,
    }
}

pub(super) fn charger(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.04, 0.06);
    let w = range(rng, 0.03, 0.045);
    let h = range(rng, 0.02, 0.03);
    let col = pick(rng, &[WHITE, DARK[0]]);
    let k = b.key();
    let m = b.material(Material::matte(col, k).glossy(0.4, 30.0));
    let steel = metal(b);
    let k = b.key();
    let cable_m = b.material(Material::matte(col, k));
    b.cuboid(Vec3::ZERO, Vec3::new(l, w, h) * 0.5, Quat::IDENTITY, m);
    for s in [-1.0f32, 1.0] {
        b.cuboid(
            Vec3::new(l * 0.5 + 0.008, s * w * 0.2, 0.0),
            Vec3::new(0.008, 0.001, 0.003),
            Quat::IDENTITY,
            steel,
        );
    }
    // A short cable lying on the table behind it.
    let cr = 0.0018;
    let z = -h * 0.5 + cr;
    let mut p = Vec3::new(-l * 0.5, 0.0, z);
    let mut dir = -Vec3::X;
    for _ in 0..4 {
        let turn = rng.random_range(-0.6f32..0.6);
        dir = Quat::from_rotation_z(turn) * dir;
        let q = p + dir * range(rng, 0.02, 0.035);
        b.capsule(p, q, cr, cable_m);
        p = q;
    }
    PhysicalProperties {
        density_kg_m3: range(rng, 800.0, 1400.0),
        friction: 0.6,
    }
}

pub(super) fn headset(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let radius = range(rng, 0.07, 0.085);
    let tube = range(rng, 0.008, 0.011);
    let cup_r = range(rng, 0.028, 0.038);
    let cup_t = range(rng, 0.02, 0.03);
    let col = pick(rng, &[DARK[0], WHITE, BRIGHT[0], DARK[2]]);
    let k = b.key();
    let band = b.material(Material::matte(col, k).glossy(0.3, 20.0));
    let k = b.key();
    let pad = b.material(
        Material::matte(mix(col, [0.1; 3], 0.5), k)
            .mottled(0.1)
            .with(Pattern::Rim {
                colour: [0.08, 0.08, 0.08],
                axis: 1,
                inner: cup_r * 0.7,
            }),
    );
    // Lying flat: a half ring of capsules with an ear cup at each end.
    let z = -cup_t * 0.5 + tube;
    b.arc(
        Vec3::new(0.0, 0.0, z),
        Vec3::X,
        Vec3::Y,
        radius,
        0.0,
        PI,
        6,
        tube,
        tube,
        band,
    );
    for s in [-1.0f32, 1.0] {
        let c = Vec3::new(s * radius, -cup_r * 0.6, 0.0);
        b.cylinder(
            c - Vec3::Z * cup_t * 0.5,
            c + Vec3::Z * cup_t * 0.5,
            cup_r,
            pad,
        );
    }
    PhysicalProperties {
        density_kg_m3: range(rng, 300.0, 600.0),
        friction: 0.6,
    }
}

pub(super) fn shaver(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.017, 0.022);
    let l = range(rng, 0.08, 0.11);
    let col = pick(rng, &[DARK[0], DARK[1], [0.7, 0.72, 0.75], DARK[2]]);
    let k = b.key();
    let body = b.material(
        Material::matte(col, k)
            .glossy(0.5, 30.0)
            .with(Pattern::Stripes {
                colour: mix(col, [0.8; 3], 0.4),
                axis: 1,
                period: 0.03,
                duty: 0.1,
            }),
    );
    let steel = metal(b);
    let x0 = -l * 0.5;
    b.capsule(
        Vec3::new(x0 + r, 0.0, 0.0),
        Vec3::new(-x0 - 0.02, 0.0, 0.0),
        r,
        body,
    );
    b.cuboid(
        Vec3::new(-x0 - 0.01, 0.0, 0.004),
        Vec3::new(0.012, r * 1.25, r * 0.9),
        Quat::IDENTITY,
        steel,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 600.0, 900.0),
        friction: 0.5,
    }
}

pub(super) fn watch(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.017, 0.022);
    let t = range(rng, 0.008, 0.012);
    let strap_l = range(rng, 0.05, 0.07);
    let strap_w = r * range(rng, 0.85, 1.0);
    let dial = pick(rng, &[WHITE, DARK[0], [0.1, 0.2, 0.4]]);
    let case = pick(rng, &[METAL, [0.8, 0.65, 0.3], DARK[0]]);
    let k = b.key();
    let face = b.material(
        Material::matte(case, k)
            .glossy(0.8, 50.0)
            .with(Pattern::Faces {
                axis: 1,
                top: Some(dial),
                sides: None,
            }),
    );
    let k = b.key();
    let strap_col = pick(rng, &[[0.35, 0.2, 0.1], DARK[0], METAL]);
    let strap = b.material(Material::matte(strap_col, k).mottled(0.08));
    b.cylinder(
        Vec3::new(0.0, 0.0, -t * 0.5),
        Vec3::new(0.0, 0.0, t * 0.5),
        r,
        face,
    );
    for s in [-1.0f32, 1.0] {
        b.cuboid(
            Vec3::new(0.0, s * (r + strap_l * 0.5 - 0.003), -t * 0.5 + 0.002),
            Vec3::new(strap_w * 0.5, strap_l * 0.5, 0.002),
            Quat::IDENTITY,
            strap,
        );
    }
    PhysicalProperties {
        density_kg_m3: range(rng, 1200.0, 2500.0),
        friction: 0.6,
    }
}
