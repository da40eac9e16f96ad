//! The tools the families build with: [`Builder`] (parts and materials of one object, with
//! one method per primitive shape) and the shared palettes and random helpers.

use super::Part;
use crate::shapes::{PoseRecord, Primitive};
use crate::texture::{Material, Rgb};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::Vec3;
use std::f32::consts::{PI, TAU};

/// Collects parts and materials for one object.
pub(super) struct Builder {
    pub(super) parts: Vec<Part>,
    pub(super) materials: Vec<Material>,
    key: u64,
}

impl Builder {
    pub(super) fn new(key: u64) -> Self {
        Self {
            parts: Vec::new(),
            materials: Vec::new(),
            key,
        }
    }

    /// Adds a material, returns its index.
    pub(super) fn material(&mut self, m: Material) -> u8 {
        self.materials.push(m);
        (self.materials.len() - 1) as u8
    }

    /// A fresh key for a material's noise.
    pub(super) fn key(&mut self) -> u64 {
        self.key = crate::rng::mix64(self.key);
        self.key
    }

    pub(super) fn add(&mut self, primitive: Primitive, at: Vec3, rot: Quat, material: u8) {
        self.parts.push(Part {
            primitive,
            pose: PoseRecord::new(at, rot),
            material,
        });
    }

    pub(super) fn cuboid(&mut self, at: Vec3, half: Vec3, rot: Quat, m: u8) {
        self.add(
            Primitive::Cuboid {
                half_extents: half.to_array(),
            },
            at,
            rot,
            m,
        );
    }

    pub(super) fn ball(&mut self, at: Vec3, r: f32, m: u8) {
        self.add(Primitive::Ball { radius: r }, at, Quat::IDENTITY, m);
    }

    /// A cylinder whose axis runs from `a` to `b`.
    pub(super) fn cylinder(&mut self, a: Vec3, b: Vec3, r: f32, m: u8) {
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
    pub(super) fn capsule(&mut self, a: Vec3, b: Vec3, r: f32, m: u8) {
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
    pub(super) fn cone(&mut self, base: Vec3, apex: Vec3, r: f32, m: u8) {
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
    pub(super) fn hull(&mut self, pts: &[Vec3], m: u8) {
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
    pub(super) fn frustum(&mut self, a: Vec3, b: Vec3, ra: f32, rb: f32, m: u8) {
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
    pub(super) fn ring(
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
    pub(super) fn arc(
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
pub(super) fn along(a: Vec3, b: Vec3) -> (Vec3, Quat, f32) {
    let d = b - a;
    let len = d.length().max(1e-5);
    (
        (a + b) * 0.5,
        Quat::from_rotation_arc(Vec3::Y, d / len),
        len * 0.5,
    )
}

pub(super) fn range(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    rng.random_range(lo..hi)
}

/// A colour from a palette, slightly varied.
pub(super) fn pick(rng: &mut ChaCha8Rng, palette: &[Rgb]) -> Rgb {
    let c = palette[rng.random_range(0..palette.len())];
    let j = 0.06;
    let s = 1.0 + rng.random_range(-j..j);
    [
        (c[0] * s + rng.random_range(-0.03..0.03)).clamp(0.0, 1.0),
        (c[1] * s + rng.random_range(-0.03..0.03)).clamp(0.0, 1.0),
        (c[2] * s + rng.random_range(-0.03..0.03)).clamp(0.0, 1.0),
    ]
}

pub(super) const BRIGHT: [Rgb; 8] = [
    [0.85, 0.12, 0.12],
    [0.12, 0.35, 0.8],
    [0.1, 0.6, 0.25],
    [0.95, 0.75, 0.1],
    [0.9, 0.45, 0.1],
    [0.55, 0.2, 0.65],
    [0.1, 0.65, 0.7],
    [0.9, 0.4, 0.6],
];
pub(super) const DARK: [Rgb; 4] = [
    [0.06, 0.06, 0.07],
    [0.2, 0.2, 0.22],
    [0.1, 0.12, 0.25],
    [0.3, 0.05, 0.05],
];
pub(super) const METAL: Rgb = [0.68, 0.69, 0.72];
pub(super) const WHITE: Rgb = [0.92, 0.92, 0.9];

pub(super) fn metal(b: &mut Builder) -> u8 {
    let k = b.key();
    b.material(
        Material::matte(METAL, k)
            .glossy(0.8, 40.0)
            .mottled(0.06)
            .dropout(0.04),
    )
}
