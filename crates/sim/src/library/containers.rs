//! Round containers and rolls: bottle, cup, cans, tape, toothpaste.
//!
//! Each family builds its object in its natural resting pose (see [`super`]) and returns
//! its [`PhysicalProperties`].

use super::PhysicalProperties;
use super::builder::{BRIGHT, Builder, DARK, METAL, WHITE, pick, range};
use crate::texture::{Material, Pattern};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Vec3;
use std::f32::consts::{PI, TAU};

pub(super) fn bottle(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.028, 0.04);
    let body_l = range(rng, 0.13, 0.19);
    let shoulder = range(rng, 0.025, 0.045);
    let neck_r = range(rng, 0.011, 0.014);
    let plastic = pick(
        rng,
        &[
            [0.55, 0.75, 0.9],
            [0.35, 0.65, 0.4],
            [0.85, 0.88, 0.9],
            [0.7, 0.45, 0.2],
        ],
    );
    let k = b.key();
    let label_col = pick(rng, &BRIGHT);
    let body = b.material(
        Material::matte(plastic, k)
            .glossy(0.8, 70.0)
            .mottled(0.02)
            .dropout(0.12)
            .with(Pattern::Band {
                colour: label_col,
                axis: 1,
                from: -body_l * 0.2,
                to: body_l * 0.2,
                ink: Some(WHITE),
            }),
    );
    let k = b.key();
    let cap = b.material(Material::matte(pick(rng, &BRIGHT), k).glossy(0.3, 20.0));
    // Lying along x.
    let x0 = -(body_l + shoulder + 0.03) * 0.5;
    b.cylinder(
        Vec3::new(x0, 0.0, 0.0),
        Vec3::new(x0 + body_l, 0.0, 0.0),
        r,
        body,
    );
    let x1 = x0 + body_l;
    b.frustum(
        Vec3::new(x1 - 0.001, 0.0, 0.0),
        Vec3::new(x1 + shoulder, 0.0, 0.0),
        r,
        neck_r,
        body,
    );
    let x2 = x1 + shoulder;
    b.cylinder(
        Vec3::new(x2 - 0.001, 0.0, 0.0),
        Vec3::new(x2 + 0.015, 0.0, 0.0),
        neck_r,
        body,
    );
    b.cylinder(
        Vec3::new(x2 + 0.015, 0.0, 0.0),
        Vec3::new(x2 + 0.03, 0.0, 0.0),
        neck_r + 0.002,
        cap,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 300.0, 700.0),
        friction: 0.5,
    }
}

pub(super) fn cup(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.035, 0.045);
    let h = range(rng, 0.075, 0.1);
    let wall = range(rng, 0.004, 0.006);
    let col = pick(
        rng,
        &[WHITE, BRIGHT[0], BRIGHT[1], BRIGHT[3], DARK[0], BRIGHT[2]],
    );
    let k = b.key();
    let m = if rng.random_bool(0.4) {
        Material::matte(col, k)
            .glossy(0.6, 40.0)
            .with(Pattern::Stripes {
                colour: pick(rng, &BRIGHT),
                axis: 2,
                period: range(rng, 0.012, 0.03),
                duty: 0.35,
            })
    } else {
        Material::matte(col, k).glossy(0.6, 40.0)
    };
    let m = b.material(m);
    // Upright; the wall is a ring of 24 segments (with 14, the 26 deg between neighbours
    // left ridges inside the cup that a pad met far off the closing axis), the bottom a
    // disc, the handle an arc.
    b.ring(Vec3::ZERO, Vec3::Z, r - wall, r, h, 24, m);
    b.cylinder(
        Vec3::new(0.0, 0.0, -h * 0.5),
        Vec3::new(0.0, 0.0, -h * 0.5 + 0.007),
        r - wall * 0.5,
        m,
    );
    let hr = h * range(rng, 0.28, 0.36);
    b.arc(
        Vec3::new(r, 0.0, 0.0),
        Vec3::Z,
        Vec3::X,
        hr,
        -0.2,
        PI + 0.2,
        4,
        0.005,
        0.005,
        m,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 1500.0, 2200.0),
        friction: 0.6,
    }
}

pub(super) fn can(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.026, 0.034);
    let h = range(rng, 0.09, 0.125);
    let col = pick(
        rng,
        &[BRIGHT[0], BRIGHT[1], BRIGHT[2], [0.75, 0.76, 0.8], DARK[0]],
    );
    let k = b.key();
    let m = b.material(
        Material::matte(col, k)
            .glossy(0.9, 50.0)
            .mottled(0.02)
            .dropout(0.05)
            .with(Pattern::Band {
                colour: pick(rng, &[WHITE, BRIGHT[3], [0.75, 0.76, 0.8]]),
                axis: 1,
                from: -h * 0.12,
                to: h * 0.08,
                ink: Some(col),
            }),
    );
    let k = b.key();
    let lid = b.material(Material::matte(METAL, k).glossy(0.8, 40.0));
    // Standing upright (axis z).
    b.cylinder(
        Vec3::new(0.0, 0.0, -h * 0.5),
        Vec3::new(0.0, 0.0, h * 0.5 - 0.002),
        r,
        m,
    );
    b.cylinder(
        Vec3::new(0.0, 0.0, h * 0.5 - 0.0021),
        Vec3::new(0.0, 0.0, h * 0.5),
        r * 0.97,
        lid,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 400.0, 900.0),
        friction: 0.45,
    }
}

pub(super) fn tape(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let outer = range(rng, 0.04, 0.055);
    let inner = outer - range(rng, 0.008, 0.02);
    let width = range(rng, 0.012, 0.05);
    let col = pick(
        rng,
        &[
            [0.78, 0.62, 0.35],
            [0.86, 0.82, 0.66],
            BRIGHT[1],
            BRIGHT[0],
            [0.85, 0.85, 0.8],
        ],
    );
    let k = b.key();
    let m = b.material(Material::matte(col, k).glossy(0.5, 30.0).mottled(0.05));
    let k = b.key();
    let core = b.material(Material::matte([0.6, 0.5, 0.38], k).mottled(0.08));
    b.ring(Vec3::ZERO, Vec3::Z, inner + 0.002, outer, width, 12, m);
    b.ring(Vec3::ZERO, Vec3::Z, inner, inner + 0.0025, width, 12, core);
    PhysicalProperties {
        density_kg_m3: range(rng, 600.0, 1000.0),
        friction: 0.7,
    }
}

pub(super) fn toothpaste(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.12, 0.19);
    let r = range(rng, 0.016, 0.021);
    let brand = pick(rng, &[BRIGHT[0], BRIGHT[1], BRIGHT[2], BRIGHT[6]]);
    let k = b.key();
    let body = b.material(
        Material::matte(WHITE, k)
            .glossy(0.35, 25.0)
            .with(Pattern::Band {
                colour: brand,
                axis: 0,
                from: -l * 0.2,
                to: l * 0.25,
                ink: Some(WHITE),
            }),
    );
    let k = b.key();
    let cap = b.material(Material::matte(pick(rng, &[WHITE, brand, DARK[0]]), k).glossy(0.4, 30.0));
    let mut pts = Vec::new();
    for i in 0..14 {
        let a = i as f32 / 14.0 * TAU;
        pts.push(Vec3::new(-l * 0.5, a.cos() * r, a.sin() * r));
    }
    let flat = r * 1.3;
    for (y, z) in [
        (-flat, -0.0015),
        (flat, -0.0015),
        (-flat, 0.0015),
        (flat, 0.0015),
    ] {
        pts.push(Vec3::new(l * 0.5, y, z));
    }
    b.hull(&pts, body);
    b.cylinder(
        Vec3::new(-l * 0.5 - range(rng, 0.012, 0.02), 0.0, 0.0),
        Vec3::new(-l * 0.5 + 0.001, 0.0, 0.0),
        r * 0.75,
        cap,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 700.0, 1000.0),
        friction: 0.6,
    }
}
