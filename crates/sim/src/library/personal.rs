//! Personal and sports items: pen, toothbrush, glasses, umbrella, badminton
//! (shuttlecock), wrist developer.
//!
//! Each family builds its object in its natural resting pose (see [`super`]) and returns
//! its [`PhysicalProperties`].

use super::PhysicalProperties;
use super::builder::{BRIGHT, Builder, DARK, WHITE, metal, pick, range};
use crate::texture::{Material, Pattern, mix};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::Vec3;

pub(super) fn pen(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let r = range(rng, 0.004, 0.0065);
    let l = range(rng, 0.12, 0.15);
    let body_col = pick(
        rng,
        &[BRIGHT[1], DARK[0], BRIGHT[0], WHITE, [0.7, 0.72, 0.75]],
    );
    let k = b.key();
    let body = b.material(Material::matte(body_col, k).glossy(0.5, 40.0));
    let k = b.key();
    let cap = b.material(
        Material::matte(pick(rng, &[BRIGHT[1], DARK[0], BRIGHT[0]]), k).glossy(0.5, 40.0),
    );
    let steel = metal(b);
    let x0 = -l * 0.5;
    b.cylinder(
        Vec3::new(x0 + 0.012, 0.0, 0.0),
        Vec3::new(-x0, 0.0, 0.0),
        r,
        body,
    );
    b.cone(
        Vec3::new(x0 + 0.012, 0.0, 0.0),
        Vec3::new(x0, 0.0, 0.0),
        r,
        steel,
    );
    if rng.random_bool(0.6) {
        b.cylinder(
            Vec3::new(-x0 - 0.045, 0.0, 0.0),
            Vec3::new(-x0 + 0.002, 0.0, 0.0),
            r + 0.0008,
            cap,
        );
    }
    PhysicalProperties {
        density_kg_m3: range(rng, 800.0, 1200.0),
        friction: 0.5,
    }
}

pub(super) fn toothbrush(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.13, 0.155);
    let col = pick(rng, &BRIGHT);
    let k = b.key();
    let handle = b.material(
        Material::matte(col, k)
            .glossy(0.5, 40.0)
            .with(Pattern::Band {
                colour: WHITE,
                axis: 1,
                from: -0.01,
                to: 0.015,
                ink: None,
            }),
    );
    let k = b.key();
    let bristle_col = pick(rng, &[WHITE, [0.5, 0.8, 0.95]]);
    let bristles = b.material(Material::matte(bristle_col, k).with(Pattern::Grid {
        colour: mix(bristle_col, [0.3; 3], 0.4),
        axis: 2,
        period: 0.003,
        radius: 0.35,
    }));
    let r = range(rng, 0.005, 0.007);
    let x0 = -l * 0.5;
    b.capsule(
        Vec3::new(x0 + r, 0.0, 0.0),
        Vec3::new(x0 + l * 0.72, 0.0, 0.0),
        r,
        handle,
    );
    b.capsule(
        Vec3::new(x0 + l * 0.72, 0.0, 0.0),
        Vec3::new(x0 + l - 0.028, 0.0, 0.0),
        r * 0.55,
        handle,
    );
    let head = Vec3::new(x0 + l - 0.015, 0.0, 0.0);
    b.cuboid(
        head,
        Vec3::new(0.0145, 0.0055, 0.0035),
        Quat::IDENTITY,
        handle,
    );
    b.cuboid(
        head + Vec3::new(0.0, 0.0, 0.0035 + 0.005),
        Vec3::new(0.012, 0.005, 0.005),
        Quat::IDENTITY,
        bristles,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 900.0, 1200.0),
        friction: 0.5,
    }
}

pub(super) fn glasses(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let lr = range(rng, 0.02, 0.026);
    let bridge = range(rng, 0.014, 0.02);
    let frame_col = pick(
        rng,
        &[DARK[0], [0.45, 0.3, 0.15], [0.7, 0.7, 0.72], BRIGHT[0]],
    );
    let k = b.key();
    let lens = b.material(
        Material::matte([0.55, 0.6, 0.62], k)
            .glossy(0.9, 80.0)
            .mottled(0.0)
            .dropout(0.5)
            .with(Pattern::Rim {
                colour: frame_col,
                axis: 1,
                inner: lr * 0.82,
            }),
    );
    let k = b.key();
    let frame = b.material(Material::matte(frame_col, k).glossy(0.5, 40.0));
    // Lying flat, lenses down, temples open behind (towards +y).
    let t = 0.003;
    for s in [-1.0f32, 1.0] {
        let c = Vec3::new(s * (bridge * 0.5 + lr), 0.0, 0.0);
        b.cylinder(c - Vec3::Z * t, c + Vec3::Z * t, lr, lens);
        let temple_x = s * (bridge * 0.5 + 2.0 * lr + 0.001);
        b.cuboid(
            Vec3::new(temple_x, 0.065, t),
            Vec3::new(0.002, 0.065, 0.002),
            Quat::IDENTITY,
            frame,
        );
    }
    b.cuboid(
        Vec3::new(0.0, 0.0, t),
        Vec3::new(bridge * 0.5 + 0.002, 0.002, 0.002),
        Quat::IDENTITY,
        frame,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 700.0, 1200.0),
        friction: 0.5,
    }
}

pub(super) fn umbrella(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.2, 0.28);
    let r0 = range(rng, 0.022, 0.03);
    let col = pick(rng, &[DARK[0], DARK[2], BRIGHT[0], BRIGHT[5], BRIGHT[1]]);
    let k = b.key();
    let cloth = b.material(
        Material::matte(col, k)
            .mottled(0.08)
            .with(Pattern::Stripes {
                colour: mix(col, [0.0; 3], 0.4),
                axis: 1,
                period: range(rng, 0.02, 0.04),
                duty: 0.15,
            }),
    );
    let k = b.key();
    let handle = b.material(Material::matte(pick(rng, &DARK), k).glossy(0.4, 30.0));
    let x0 = -l * 0.5;
    b.frustum(
        Vec3::new(x0 + 0.08, 0.0, 0.0),
        Vec3::new(-x0, 0.0, 0.0),
        r0,
        r0 * 0.45,
        cloth,
    );
    b.cylinder(
        Vec3::new(x0, 0.0, 0.0),
        Vec3::new(x0 + 0.081, 0.0, 0.0),
        r0 * 0.55,
        handle,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 200.0, 400.0),
        friction: 0.6,
    }
}

pub(super) fn shuttlecock(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let cork = range(rng, 0.012, 0.014);
    let skirt = range(rng, 0.03, 0.034);
    let l = range(rng, 0.055, 0.065);
    let k = b.key();
    let feathers = b.material(
        Material::matte([0.95, 0.95, 0.92], k).with(Pattern::Stripes {
            colour: [0.8, 0.8, 0.78],
            axis: 1,
            period: 0.006,
            duty: 0.2,
        }),
    );
    let k = b.key();
    let cork_m = b.material(
        Material::matte(pick(rng, &[[0.85, 0.75, 0.55], WHITE]), k).with(Pattern::Band {
            colour: pick(rng, &[BRIGHT[0], BRIGHT[1], BRIGHT[2]]),
            axis: 0,
            from: 0.003,
            to: 0.006,
            ink: None,
        }),
    );
    // Lying on its side along x: the cork at -x.
    b.ball(Vec3::new(-l * 0.5, 0.0, 0.0), cork, cork_m);
    b.frustum(
        Vec3::new(-l * 0.5 + cork * 0.6, 0.0, 0.0),
        Vec3::new(l * 0.5, 0.0, 0.0),
        cork * 0.8,
        skirt,
        feathers,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 60.0, 120.0),
        friction: 0.6,
    }
}

pub(super) fn wrist_developer(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.09, 0.115);
    let r = range(rng, 0.01, 0.013);
    let half_angle = range(rng, 0.2, 0.35);
    let col = pick(rng, &[DARK[0], BRIGHT[0], BRIGHT[1], BRIGHT[4]]);
    let k = b.key();
    let foam = b.material(Material::matte(col, k).mottled(0.1).with(Pattern::Noise {
        colour: mix(col, [0.0; 3], 0.3),
        frequency: 500.0,
        amount: 0.4,
    }));
    let steel = metal(b);
    let apex = Vec3::new(-l * 0.5, 0.0, 0.0);
    for s in [-1.0f32, 1.0] {
        let dir = Vec3::new(half_angle.cos(), s * half_angle.sin(), 0.0);
        b.capsule(apex + dir * 0.025, apex + dir * l, r, foam);
    }
    b.cylinder(
        apex - Vec3::new(0.0, 0.0, r * 0.9),
        apex + Vec3::new(0.0, 0.0, r * 0.9),
        0.014,
        steel,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 500.0, 900.0),
        friction: 0.7,
    }
}
