//! Hand tools: screwdriver, knife, wrench, pliers, stapler.
//!
//! Each family builds its object in its natural resting pose (see [`super`]) and returns
//! its [`PhysicalProperties`].

use super::PhysicalProperties;
use super::builder::{BRIGHT, Builder, DARK, metal, pick, range};
use crate::texture::{Material, Pattern, mix};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::Vec3;

pub(super) fn screwdriver(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let shaft_r = range(rng, 0.0025, 0.004);
    let shaft_l = range(rng, 0.05, 0.12);
    let grip_r = range(rng, 0.011, 0.016);
    let grip_l = range(rng, 0.07, 0.10);
    let k = b.key();
    let grip_col = pick(rng, &BRIGHT);
    let grip = b.material(
        Material::matte(grip_col, k)
            .glossy(0.3, 20.0)
            .with(Pattern::Stripes {
                colour: pick(rng, &DARK),
                axis: 1,
                period: range(rng, 0.01, 0.025),
                duty: 0.3,
            }),
    );
    let steel = metal(b);
    // Lying along x on the grip; the thinner shaft floats above the table.
    let z_axis = 0.0;
    b.capsule(
        Vec3::new(-grip_l * 0.5 + grip_r, 0.0, z_axis),
        Vec3::new(grip_l * 0.5 - grip_r, 0.0, z_axis),
        grip_r,
        grip,
    );
    let x0 = grip_l * 0.5;
    b.cylinder(
        Vec3::new(x0, 0.0, z_axis),
        Vec3::new(x0 + shaft_l, 0.0, z_axis),
        shaft_r,
        steel,
    );
    if rng.random_bool(0.5) {
        b.cuboid(
            Vec3::new(x0 + shaft_l + 0.004, 0.0, z_axis),
            Vec3::new(0.004, shaft_r * 1.3, shaft_r * 0.35),
            Quat::IDENTITY,
            steel,
        );
    } else {
        b.cone(
            Vec3::new(x0 + shaft_l, 0.0, z_axis),
            Vec3::new(x0 + shaft_l + 0.008, 0.0, z_axis),
            shaft_r,
            steel,
        );
    }
    PhysicalProperties {
        density_kg_m3: range(rng, 700.0, 1100.0),
        friction: 0.6,
    }
}

pub(super) fn knife(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let blade = range(rng, 0.09, 0.14);
    let bw = range(rng, 0.016, 0.026);
    let handle_l = range(rng, 0.08, 0.11);
    let steel = metal(b);
    let k = b.key();
    let handle_col = pick(rng, &[DARK[0], [0.45, 0.28, 0.15], BRIGHT[0], BRIGHT[3]]);
    let handle = b.material(Material::matte(handle_col, k).with(Pattern::Wood {
        colour: mix(handle_col, [0.0; 3], 0.4),
        frequency: 400.0,
    }));
    let t = 0.001;
    let pts = [
        Vec3::new(0.0, -bw * 0.5, -t),
        Vec3::new(0.0, bw * 0.5, -t),
        Vec3::new(0.0, -bw * 0.5, t),
        Vec3::new(0.0, bw * 0.5, t),
        Vec3::new(blade, bw * 0.35, -t),
        Vec3::new(blade, bw * 0.35, t),
        Vec3::new(blade * 0.8, -bw * 0.3, -t),
        Vec3::new(blade * 0.8, -bw * 0.3, t),
    ];
    b.hull(&pts, steel);
    let hh = range(rng, 0.006, 0.008);
    b.cuboid(
        Vec3::new(-handle_l * 0.5 + 0.001, 0.0, hh - t),
        Vec3::new(handle_l * 0.5, range(rng, 0.008, 0.011), hh),
        Quat::IDENTITY,
        handle,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 1500.0, 3000.0),
        friction: 0.5,
    }
}

pub(super) fn wrench(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.12, 0.2);
    let w = range(rng, 0.012, 0.018);
    let t = range(rng, 0.004, 0.007);
    let steel = metal(b);
    b.cuboid(
        Vec3::ZERO,
        Vec3::new(l * 0.5, w * 0.5, t * 0.5),
        Quat::IDENTITY,
        steel,
    );
    // Open end: two prongs around a gap.
    let gap = w * range(rng, 0.7, 1.0);
    let prong = w * 0.6;
    let x = l * 0.5 + prong * 0.5;
    for s in [-1.0f32, 1.0] {
        b.cuboid(
            Vec3::new(x + prong * 0.5, s * (gap * 0.5 + prong * 0.5), 0.0),
            Vec3::new(prong, prong * 0.5, t * 0.5),
            Quat::from_rotation_z(s * 0.25),
            steel,
        );
    }
    b.cuboid(
        Vec3::new(x - prong * 0.3, 0.0, 0.0),
        Vec3::new(prong * 0.5, gap * 0.5 + prong * 0.4, t * 0.5),
        Quat::IDENTITY,
        steel,
    );
    // Ring end as a disc.
    b.cylinder(
        Vec3::new(-l * 0.5 - w * 0.4, 0.0, -t * 0.5),
        Vec3::new(-l * 0.5 - w * 0.4, 0.0, t * 0.5),
        w * 0.85,
        steel,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 6000.0, 7800.0),
        friction: 0.45,
    }
}

pub(super) fn pliers(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.1, 0.125);
    let r = range(rng, 0.006, 0.008);
    let half_angle = range(rng, 0.07, 0.13);
    let col = pick(rng, &[BRIGHT[0], BRIGHT[1], BRIGHT[3], DARK[0]]);
    let k = b.key();
    let grip = b.material(Material::matte(col, k).glossy(0.3, 20.0));
    let steel = metal(b);
    let pivot = Vec3::new(0.02, 0.0, 0.0);
    for s in [-1.0f32, 1.0] {
        let dir = Vec3::new(-half_angle.cos(), s * half_angle.sin(), 0.0);
        b.capsule(pivot + dir * 0.012, pivot + dir * l, r, grip);
    }
    let jaw = range(rng, 0.035, 0.05);
    let t = 0.0045;
    let pts = [
        pivot + Vec3::new(-0.006, -0.009, -t),
        pivot + Vec3::new(-0.006, 0.009, -t),
        pivot + Vec3::new(-0.006, -0.009, t),
        pivot + Vec3::new(-0.006, 0.009, t),
        pivot + Vec3::new(jaw, -0.002, -t * 0.6),
        pivot + Vec3::new(jaw, 0.002, -t * 0.6),
        pivot + Vec3::new(jaw, -0.002, t * 0.6),
        pivot + Vec3::new(jaw, 0.002, t * 0.6),
    ];
    b.hull(&pts, steel);
    PhysicalProperties {
        density_kg_m3: range(rng, 3000.0, 5000.0),
        friction: 0.5,
    }
}

pub(super) fn stapler(b: &mut Builder, rng: &mut ChaCha8Rng) -> PhysicalProperties {
    let l = range(rng, 0.12, 0.18);
    let w = range(rng, 0.035, 0.045);
    let k = b.key();
    let base = b.material(Material::matte(pick(rng, &DARK), k).glossy(0.3, 20.0));
    let k = b.key();
    let top_col = pick(rng, &[BRIGHT[0], BRIGHT[1], DARK[0], [0.6, 0.6, 0.62]]);
    let top = b.material(Material::matte(top_col, k).glossy(0.5, 30.0));
    b.cuboid(
        Vec3::new(0.0, 0.0, 0.006),
        Vec3::new(l * 0.5, w * 0.5, 0.006),
        Quat::IDENTITY,
        base,
    );
    let tilt = range(rng, 0.03, 0.09);
    b.cuboid(
        Vec3::new(0.0, 0.0, 0.012 + 0.011 + l * 0.5 * tilt * 0.5),
        Vec3::new(l * 0.48, w * 0.45, 0.011),
        Quat::from_rotation_y(tilt),
        top,
    );
    b.cuboid(
        Vec3::new(-l * 0.42, 0.0, 0.022),
        Vec3::new(l * 0.07, w * 0.44, 0.012),
        Quat::IDENTITY,
        base,
    );
    PhysicalProperties {
        density_kg_m3: range(rng, 900.0, 1400.0),
        friction: 0.6,
    }
}
