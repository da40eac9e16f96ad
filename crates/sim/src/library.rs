//! The object library: one procedural family per VMRD class.
//!
//! Each family draws an object from per-class size ranges (metres, close to the real
//! objects) and a per-class colour/texture family, built from convex primitives
//! ([`crate::shapes::Primitive`]) placed in the object's frame. The object frame is the
//! object's *natural resting pose*: `z` up, origin near the middle, lowest point near
//! `z = -height / 2` (a cup stands, a bottle lies on its side, a book lies flat).

use crate::SimError;
use crate::shapes::{PoseRecord, Primitive, mapped_aabb};
use crate::texture::{Material, Pattern, Rgb, mix};
use mtgrasp_data::VMRD_CLASSES;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::Vec3;
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_PI_2, PI, TAU};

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

/// Generates an object of class `class` (VMRD index).
pub fn generate(class: usize, rng: &mut ChaCha8Rng) -> Result<ObjectModel, SimError> {
    let mut b = Builder::new(rng.random());
    let (density, friction) = match VMRD_CLASSES.get(class) {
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
        density,
        friction,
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

/// Collects parts and materials for one object.
struct Builder {
    parts: Vec<Part>,
    materials: Vec<Material>,
    key: u64,
}

impl Builder {
    fn new(key: u64) -> Self {
        Self {
            parts: Vec::new(),
            materials: Vec::new(),
            key,
        }
    }

    /// Adds a material, returns its index.
    fn material(&mut self, m: Material) -> u8 {
        self.materials.push(m);
        (self.materials.len() - 1) as u8
    }

    /// A fresh key for a material's noise.
    fn key(&mut self) -> u64 {
        self.key = crate::rng::mix64(self.key);
        self.key
    }

    fn add(&mut self, primitive: Primitive, at: Vec3, rot: Quat, material: u8) {
        self.parts.push(Part {
            primitive,
            pose: PoseRecord::new(at, rot),
            material,
        });
    }

    fn cuboid(&mut self, at: Vec3, half: Vec3, rot: Quat, m: u8) {
        self.add(
            Primitive::Cuboid {
                half_extents: half.to_array(),
            },
            at,
            rot,
            m,
        );
    }

    fn ball(&mut self, at: Vec3, r: f32, m: u8) {
        self.add(Primitive::Ball { radius: r }, at, Quat::IDENTITY, m);
    }

    /// A cylinder whose axis runs from `a` to `b`.
    fn cylinder(&mut self, a: Vec3, b: Vec3, r: f32, m: u8) {
        let (mid, rot, hh) = along(a, b);
        self.add(
            Primitive::Cylinder {
                half_height: hh,
                radius: r,
            },
            mid,
            rot,
            m,
        );
    }

    /// A capsule whose segment runs from `a` to `b`.
    fn capsule(&mut self, a: Vec3, b: Vec3, r: f32, m: u8) {
        let (mid, rot, hh) = along(a, b);
        self.add(
            Primitive::Capsule {
                half_height: hh,
                radius: r,
            },
            mid,
            rot,
            m,
        );
    }

    /// A cone with its base centre at `base` and apex at `apex`.
    fn cone(&mut self, base: Vec3, apex: Vec3, r: f32, m: u8) {
        let (mid, rot, hh) = along(base, apex);
        self.add(
            Primitive::Cone {
                half_height: hh,
                radius: r,
            },
            mid,
            rot,
            m,
        );
    }

    /// A convex hull of object-frame points.
    fn hull(&mut self, pts: &[Vec3], m: u8) {
        self.add(
            Primitive::ConvexHull {
                points: pts.iter().map(|p| p.to_array()).collect(),
            },
            Vec3::ZERO,
            Quat::IDENTITY,
            m,
        );
    }

    /// A frustum (truncated cone) from radius `ra` at `a` to `rb` at `b`, as a hull.
    fn frustum(&mut self, a: Vec3, b: Vec3, ra: f32, rb: f32, m: u8) {
        let axis = (b - a).normalize();
        let (u, v) = axis.any_orthonormal_pair();
        let mut pts = Vec::with_capacity(32);
        for i in 0..16 {
            let t = i as f32 / 16.0 * TAU;
            let dir = u * t.cos() + v * t.sin();
            pts.push(a + dir * ra);
            pts.push(b + dir * rb);
        }
        self.hull(&pts, m);
    }

    /// A ring (annulus) of `n` box segments around `axis` through `centre`: radii
    /// `inner..outer`, extent `width` along the axis.
    #[allow(clippy::too_many_arguments)]
    fn ring(
        &mut self,
        centre: Vec3,
        axis: Vec3,
        inner: f32,
        outer: f32,
        width: f32,
        n: usize,
        m: u8,
    ) {
        let axis = axis.normalize();
        let (u, v) = axis.any_orthonormal_pair();
        let mid = (inner + outer) * 0.5;
        let half_t = mid * (PI / n as f32).tan() * 1.04 + (outer - inner) * 0.1;
        for i in 0..n {
            let a = i as f32 / n as f32 * TAU;
            let radial = u * a.cos() + v * a.sin();
            let tangent = axis.cross(radial);
            let rot = Quat::from_mat3(&rapier3d::math::Mat3::from_cols(radial, tangent, axis));
            self.cuboid(
                centre + radial * mid,
                Vec3::new((outer - inner) * 0.5, half_t, width * 0.5),
                rot.normalize(),
                m,
            );
        }
    }

    /// A chain of capsules along a circular arc in the plane spanned by `u`, `v` about
    /// `centre` (radius `radius`, angles `a0..a1`), tube radius from `r0` to `r1`.
    #[allow(clippy::too_many_arguments)]
    fn arc(
        &mut self,
        centre: Vec3,
        u: Vec3,
        v: Vec3,
        radius: f32,
        a0: f32,
        a1: f32,
        n: usize,
        r0: f32,
        r1: f32,
        m: u8,
    ) {
        let pt = |a: f32| centre + (u * a.cos() + v * a.sin()) * radius;
        for i in 0..n {
            let t0 = a0 + (a1 - a0) * i as f32 / n as f32;
            let t1 = a0 + (a1 - a0) * (i + 1) as f32 / n as f32;
            let s = (i as f32 + 0.5) / n as f32;
            // Tapered ends: thinner near both ends when r0 < r1.
            let r = r0 + (r1 - r0) * (1.0 - (2.0 * s - 1.0).abs());
            self.capsule(pt(t0), pt(t1), r, m);
        }
    }
}

/// Midpoint, rotation taking local y to `b - a`, and half length.
fn along(a: Vec3, b: Vec3) -> (Vec3, Quat, f32) {
    let d = b - a;
    let len = d.length().max(1e-5);
    (
        (a + b) * 0.5,
        Quat::from_rotation_arc(Vec3::Y, d / len),
        len * 0.5,
    )
}

fn range(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    rng.random_range(lo..hi)
}

/// A colour from a palette, slightly varied.
fn pick(rng: &mut ChaCha8Rng, palette: &[Rgb]) -> Rgb {
    let c = palette[rng.random_range(0..palette.len())];
    let j = 0.06;
    let s = 1.0 + rng.random_range(-j..j);
    [
        (c[0] * s + rng.random_range(-0.03..0.03)).clamp(0.0, 1.0),
        (c[1] * s + rng.random_range(-0.03..0.03)).clamp(0.0, 1.0),
        (c[2] * s + rng.random_range(-0.03..0.03)).clamp(0.0, 1.0),
    ]
}

const BRIGHT: [Rgb; 8] = [
    [0.85, 0.12, 0.12],
    [0.12, 0.35, 0.8],
    [0.1, 0.6, 0.25],
    [0.95, 0.75, 0.1],
    [0.9, 0.45, 0.1],
    [0.55, 0.2, 0.65],
    [0.1, 0.65, 0.7],
    [0.9, 0.4, 0.6],
];
const DARK: [Rgb; 4] = [
    [0.06, 0.06, 0.07],
    [0.2, 0.2, 0.22],
    [0.1, 0.12, 0.25],
    [0.3, 0.05, 0.05],
];
const METAL: Rgb = [0.68, 0.69, 0.72];
const WHITE: Rgb = [0.92, 0.92, 0.9];

fn metal(b: &mut Builder) -> u8 {
    let k = b.key();
    b.material(
        Material::matte(METAL, k)
            .glossy(0.8, 40.0)
            .mottled(0.06)
            .dropout(0.04),
    )
}

// ---- the 31 families: each returns (density kg/m^3, friction) ----

fn box_(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 150.0, 400.0), 0.6)
}

fn banana(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 900.0, 1000.0), 0.7)
}

fn notebook(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 500.0, 800.0), 0.6)
}

fn screwdriver(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 700.0, 1100.0), 0.6)
}

fn toothpaste(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 700.0, 1000.0), 0.6)
}

fn apple(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 750.0, 850.0), 0.7)
}

fn stapler(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 900.0, 1400.0), 0.6)
}

fn phone(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 2000.0, 2600.0), 0.5)
}

fn bottle(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 300.0, 700.0), 0.5)
}

fn pen(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 800.0, 1200.0), 0.5)
}

fn mouse(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 300.0, 500.0), 0.5)
}

fn umbrella(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 200.0, 400.0), 0.6)
}

fn remote(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 400.0, 700.0), 0.6)
}

fn can(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 400.0, 900.0), 0.45)
}

fn tape(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 600.0, 1000.0), 0.7)
}

fn knife(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 1500.0, 3000.0), 0.5)
}

fn wrench(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 6000.0, 7800.0), 0.45)
}

fn cup(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    // Upright; the wall is a ring of segments, the bottom a disc, the handle an arc.
    b.ring(Vec3::ZERO, Vec3::Z, r - wall, r, h, 14, m);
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
    (range(rng, 1500.0, 2200.0), 0.6)
}

fn charger(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 800.0, 1400.0), 0.6)
}

fn shuttlecock(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 60.0, 120.0), 0.6)
}

fn wallet(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 400.0, 700.0), 0.7)
}

fn wrist_developer(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 500.0, 900.0), 0.7)
}

fn glasses(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 700.0, 1200.0), 0.5)
}

fn pliers(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 3000.0, 5000.0), 0.5)
}

fn headset(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 300.0, 600.0), 0.6)
}

fn toothbrush(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 900.0, 1200.0), 0.5)
}

fn card(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 1200.0, 1400.0), 0.5)
}

fn paper(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 700.0, 900.0), 0.6)
}

fn towel(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 150.0, 300.0), 0.9)
}

fn shaver(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 600.0, 900.0), 0.5)
}

fn watch(b: &mut Builder, rng: &mut ChaCha8Rng) -> (f32, f32) {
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
    (range(rng, 1200.0, 2500.0), 0.6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::scene_rng;

    #[test]
    fn every_class_generates_valid_objects_of_plausible_size() {
        for class in 0..VMRD_CLASSES.len() {
            for k in 0..8 {
                let mut rng = scene_rng(11, class as u64, k, 0);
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
        let a = generate(17, &mut scene_rng(1, 2, 0, 0)).unwrap();
        let b = generate(17, &mut scene_rng(1, 2, 0, 0)).unwrap();
        assert_eq!(a, b);
        assert!(generate(31, &mut scene_rng(1, 2, 0, 0)).is_err());
    }
}
