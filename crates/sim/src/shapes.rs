//! Solid primitives the object library is built from, their physics shapes and a fast
//! analytic ray caster.
//!
//! Axes follow parry: capsules, cylinders and cones lie along their local **y** axis (a cone
//! has its apex at `+half_height`). Lengths are metres. The ray caster here answers the same
//! question as parry's `RayCast` (tested against it) but analytically, without GJK, because
//! the renderer casts one ray per pixel.

use crate::SimError;
use rapier3d::glamx::Quat;
use rapier3d::math::{Pose3, Vec3};
use rapier3d::parry::shape::{ConvexPolyhedron, Shape, SharedShape};
use serde::{Deserialize, Serialize};

/// A rigid pose as stored in files: translation (metres) and unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseRecord {
    /// Translation, metres.
    pub translation: [f32; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub rotation: [f32; 4],
}

impl PoseRecord {
    /// The identity pose.
    pub const IDENTITY: Self = Self {
        translation: [0.0; 3],
        rotation: [0.0, 0.0, 0.0, 1.0],
    };

    /// The stored pose of a rapier/parry pose.
    pub fn from_pose(p: &Pose3) -> Self {
        Self {
            translation: p.translation.to_array(),
            rotation: p.rotation.to_array(),
        }
    }

    /// The pose. A quaternion that is not unit length (beyond rounding) is renormalised,
    /// so that stored poses come back bit for bit; a zero or non-finite one is an error.
    pub fn to_pose(&self) -> Result<Pose3, SimError> {
        let q = Quat::from_array(self.rotation);
        let n = q.length();
        let t = Vec3::from_array(self.translation);
        if !(n.is_finite() && n > 1e-6 && t.is_finite()) {
            return Err(SimError::invalid(format!("bad pose {self:?}")));
        }
        let q = if (n - 1.0).abs() > 1e-5 { q / n } else { q };
        Ok(Pose3::from_parts(t, q))
    }

    /// A pose from a translation and a rotation.
    pub fn new(translation: Vec3, rotation: Quat) -> Self {
        Self::from_pose(&Pose3::from_parts(translation, rotation))
    }
}

/// One convex solid, in its own frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Primitive {
    /// A box with these half extents, metres.
    Cuboid {
        /// Half extents along x, y, z, metres.
        half_extents: [f32; 3],
    },
    /// A sphere.
    Ball {
        /// Radius, metres.
        radius: f32,
    },
    /// A capsule along local y (segment from `-half_height` to `+half_height`).
    Capsule {
        /// Half length of the inner segment, metres.
        half_height: f32,
        /// Radius, metres.
        radius: f32,
    },
    /// A cylinder along local y.
    Cylinder {
        /// Half height, metres.
        half_height: f32,
        /// Radius, metres.
        radius: f32,
    },
    /// A cone along local y, apex at `+half_height`, base at `-half_height`.
    Cone {
        /// Half height, metres.
        half_height: f32,
        /// Base radius, metres.
        radius: f32,
    },
    /// The convex hull of these points (metres).
    ConvexHull {
        /// Points, metres.
        points: Vec<[f32; 3]>,
    },
}

impl Primitive {
    /// Checks the dimensions (finite, positive) and builds the fast ray-casting form.
    pub fn prepare(&self) -> Result<Solid, SimError> {
        let pos = |v: f32, what: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(SimError::invalid(format!(
                    "{what} must be positive, got {v}"
                )))
            }
        };
        Ok(match self {
            Primitive::Cuboid { half_extents: h } => Solid::Cuboid {
                half: Vec3::new(
                    pos(h[0], "cuboid half extent")?,
                    pos(h[1], "cuboid half extent")?,
                    pos(h[2], "cuboid half extent")?,
                ),
            },
            Primitive::Ball { radius } => Solid::Ball {
                radius: pos(*radius, "ball radius")?,
            },
            Primitive::Capsule {
                half_height,
                radius,
            } => Solid::Capsule {
                half_height: pos(*half_height, "capsule half height")?,
                radius: pos(*radius, "capsule radius")?,
            },
            Primitive::Cylinder {
                half_height,
                radius,
            } => Solid::Cylinder {
                half_height: pos(*half_height, "cylinder half height")?,
                radius: pos(*radius, "cylinder radius")?,
            },
            Primitive::Cone {
                half_height,
                radius,
            } => Solid::Cone {
                half_height: pos(*half_height, "cone half height")?,
                radius: pos(*radius, "cone radius")?,
            },
            Primitive::ConvexHull { points } => {
                let pts: Vec<Vec3> = points.iter().map(|p| Vec3::from_array(*p)).collect();
                if pts.len() < 4 || !pts.iter().all(|p| p.is_finite()) {
                    return Err(SimError::invalid(
                        "convex hull needs at least 4 finite points",
                    ));
                }
                let poly = ConvexPolyhedron::from_convex_hull(&pts)
                    .filter(|p| p.mass_properties(1.0).mass() > 1e-12)
                    .ok_or_else(|| SimError::invalid("degenerate convex hull (flat points)"))?;
                let adj = poly.vertices_adj_to_face();
                let planes = poly
                    .faces()
                    .iter()
                    .map(|f| {
                        let p = poly.points()[adj[f.first_vertex_or_edge as usize] as usize];
                        (f.normal, f.normal.dot(p))
                    })
                    .collect();
                let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
                for p in poly.points() {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
                Solid::Hull {
                    planes,
                    aabb: (lo, hi),
                    points: poly.points().to_vec(),
                }
            }
        })
    }

    /// The parry shape used for physics and collision queries.
    pub fn shared_shape(&self) -> Result<SharedShape, SimError> {
        Ok(match self.prepare()? {
            Solid::Cuboid { half } => SharedShape::cuboid(half.x, half.y, half.z),
            Solid::Ball { radius } => SharedShape::ball(radius),
            Solid::Capsule {
                half_height,
                radius,
            } => SharedShape::capsule_y(half_height, radius),
            Solid::Cylinder {
                half_height,
                radius,
            } => SharedShape::cylinder(half_height, radius),
            Solid::Cone {
                half_height,
                radius,
            } => SharedShape::cone(half_height, radius),
            Solid::Hull { points, .. } => SharedShape::convex_hull(&points)
                .ok_or_else(|| SimError::invalid("degenerate convex hull"))?,
        })
    }
}

/// A primitive ready for analytic queries (see [`Primitive::prepare`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Solid {
    /// Box.
    Cuboid {
        /// Half extents, metres.
        half: Vec3,
    },
    /// Sphere.
    Ball {
        /// Radius, metres.
        radius: f32,
    },
    /// Capsule along y.
    Capsule {
        /// Half segment length, metres.
        half_height: f32,
        /// Radius, metres.
        radius: f32,
    },
    /// Cylinder along y.
    Cylinder {
        /// Half height, metres.
        half_height: f32,
        /// Radius, metres.
        radius: f32,
    },
    /// Cone along y, apex up.
    Cone {
        /// Half height, metres.
        half_height: f32,
        /// Base radius, metres.
        radius: f32,
    },
    /// Convex polyhedron as half-spaces `n . p <= d`.
    Hull {
        /// Outward unit normals and offsets.
        planes: Vec<(Vec3, f32)>,
        /// Local bounding box `(min, max)`.
        aabb: (Vec3, Vec3),
        /// Hull vertices.
        points: Vec<Vec3>,
    },
}

impl Solid {
    /// The local axis-aligned bounding box `(min, max)`.
    pub fn local_aabb(&self) -> (Vec3, Vec3) {
        match self {
            Solid::Cuboid { half } => (-*half, *half),
            Solid::Ball { radius } => (Vec3::splat(-radius), Vec3::splat(*radius)),
            Solid::Capsule {
                half_height,
                radius,
            } => {
                let h = Vec3::new(*radius, half_height + radius, *radius);
                (-h, h)
            }
            Solid::Cylinder {
                half_height,
                radius,
            }
            | Solid::Cone {
                half_height,
                radius,
            } => {
                let h = Vec3::new(*radius, *half_height, *radius);
                (-h, h)
            }
            Solid::Hull { aabb, .. } => *aabb,
        }
    }

    /// The parameter `t >= 0` at which the ray `o + t d` (direction not necessarily unit)
    /// enters the solid, if it does before `max_t`. A ray starting inside gives `0`.
    #[inline]
    pub fn ray_entry(&self, o: Vec3, d: Vec3, max_t: f32) -> Option<f32> {
        let (t, _) = self.ray_interval(o, d)?;
        (t <= max_t).then_some(t)
    }

    /// The parameters `(t_in, t_out)`, `0 <= t_in <= t_out`, between which the ray
    /// `o + t d` is inside the solid (convex, so one interval); `t_in = 0` when `o` is
    /// inside.
    #[inline]
    pub fn ray_interval(&self, o: Vec3, d: Vec3) -> Option<(f32, f32)> {
        match self {
            Solid::Cuboid { half } => slab_interval(o, d, -*half, *half),
            Solid::Ball { radius } => ball_interval(o, d, Vec3::ZERO, *radius),
            Solid::Capsule {
                half_height,
                radius,
            } => {
                // Convex: the union of the three pieces' intervals is one interval.
                let c = Vec3::new(0.0, *half_height, 0.0);
                [
                    cylinder_interval(o, d, *half_height, *radius),
                    ball_interval(o, d, c, *radius),
                    ball_interval(o, d, -c, *radius),
                ]
                .into_iter()
                .flatten()
                .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
            }
            Solid::Cylinder {
                half_height,
                radius,
            } => cylinder_interval(o, d, *half_height, *radius),
            Solid::Cone {
                half_height,
                radius,
            } => cone_interval(o, d, *half_height, *radius),
            Solid::Hull { planes, .. } => hull_interval(o, d, planes),
        }
    }

    /// The outward unit normal at a point on (or very near) the surface.
    pub fn normal_at(&self, p: Vec3) -> Vec3 {
        let n = match self {
            Solid::Cuboid { half } => {
                let q = (p / *half).abs();
                if q.x >= q.y && q.x >= q.z {
                    Vec3::new(p.x.signum(), 0.0, 0.0)
                } else if q.y >= q.z {
                    Vec3::new(0.0, p.y.signum(), 0.0)
                } else {
                    Vec3::new(0.0, 0.0, p.z.signum())
                }
            }
            Solid::Ball { .. } => p,
            Solid::Capsule { half_height, .. } => {
                p - Vec3::new(0.0, p.y.clamp(-half_height, *half_height), 0.0)
            }
            Solid::Cylinder {
                half_height,
                radius,
            } => {
                let rho = (p.x * p.x + p.z * p.z).sqrt();
                if half_height - p.y.abs() < radius - rho {
                    Vec3::new(0.0, p.y.signum(), 0.0)
                } else {
                    Vec3::new(p.x, 0.0, p.z)
                }
            }
            Solid::Cone {
                half_height,
                radius,
            } => {
                let k = radius / (2.0 * half_height);
                let rho = (p.x * p.x + p.z * p.z).sqrt();
                let f = rho - k * (half_height - p.y);
                let grad_len = (1.0 + k * k).sqrt();
                if (p.y + half_height).abs() < f.abs() / grad_len || rho < 1e-9 {
                    Vec3::new(0.0, -1.0, 0.0)
                } else {
                    Vec3::new(p.x / rho, k, p.z / rho)
                }
            }
            Solid::Hull { planes, .. } => {
                let mut best = (f32::MIN, Vec3::Z);
                for (n, d) in planes {
                    let s = n.dot(p) - d;
                    if s > best.0 {
                        best = (s, *n);
                    }
                }
                best.1
            }
        };
        n.try_normalize().unwrap_or(Vec3::Z)
    }

    /// Whether a local point is inside (or on) the solid.
    pub fn contains(&self, p: Vec3) -> bool {
        match self {
            Solid::Cuboid { half } => p.abs().cmple(*half).all(),
            Solid::Ball { radius } => p.length_squared() <= radius * radius,
            Solid::Capsule {
                half_height,
                radius,
            } => {
                let q = p - Vec3::new(0.0, p.y.clamp(-half_height, *half_height), 0.0);
                q.length_squared() <= radius * radius
            }
            Solid::Cylinder {
                half_height,
                radius,
            } => p.y.abs() <= *half_height && p.x * p.x + p.z * p.z <= radius * radius,
            Solid::Cone {
                half_height,
                radius,
            } => {
                let k = radius / (2.0 * half_height);
                p.y.abs() <= *half_height
                    && (p.x * p.x + p.z * p.z).sqrt() <= k * (half_height - p.y)
            }
            Solid::Hull { planes, .. } => planes.iter().all(|(n, d)| n.dot(p) <= *d),
        }
    }
}

/// The axis-aligned bounding box `(min, max)` of the box `(lo, hi)` once its eight corners
/// are moved by `map` (a pose or a rotation): the tight box of the moved box for any affine
/// map.
pub fn mapped_aabb((lo, hi): (Vec3, Vec3), map: impl Fn(Vec3) -> Vec3) -> (Vec3, Vec3) {
    let (mut out_lo, mut out_hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for i in 0..8 {
        let corner = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let moved = map(corner);
        out_lo = out_lo.min(moved);
        out_hi = out_hi.max(moved);
    }
    (out_lo, out_hi)
}

/// Interval of `t >= 0` inside a ball.
#[inline]
fn ball_interval(o: Vec3, d: Vec3, c: Vec3, r: f32) -> Option<(f32, f32)> {
    let oc = o - c;
    let a = d.length_squared();
    let b = oc.dot(d);
    let cc = oc.length_squared() - r * r;
    if a <= 0.0 {
        return (cc <= 0.0).then_some((0.0, 0.0));
    }
    let disc = b * b - a * cc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    let t1 = (-b + s) / a;
    if t1 < 0.0 {
        return None;
    }
    Some((((-b - s) / a).max(0.0), t1))
}

/// Interval of `t` where the ray is inside the box `[lo, hi]`, clipped to `t >= 0`.
#[inline]
fn slab_interval(o: Vec3, d: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32)> {
    let mut t0 = 0.0f32;
    let mut t1 = f32::MAX;
    for i in 0..3 {
        let (oi, di) = (o[i], d[i]);
        if di.abs() < 1e-12 {
            if oi < lo[i] || oi > hi[i] {
                return None;
            }
        } else {
            let inv = 1.0 / di;
            let (mut a, mut b) = ((lo[i] - oi) * inv, (hi[i] - oi) * inv);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

/// Interval of `t >= 0` inside the finite cylinder `x^2 + z^2 <= r^2`, `|y| <= hh`.
#[inline]
fn cylinder_interval(o: Vec3, d: Vec3, hh: f32, r: f32) -> Option<(f32, f32)> {
    let mut t0 = 0.0f32;
    let mut t1 = f32::MAX;
    // Slab in y.
    if d.y.abs() < 1e-12 {
        if o.y.abs() > hh {
            return None;
        }
    } else {
        let inv = 1.0 / d.y;
        let (mut a, mut b) = ((-hh - o.y) * inv, (hh - o.y) * inv);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        t0 = t0.max(a);
        t1 = t1.min(b);
    }
    // Infinite cylinder.
    let a = d.x * d.x + d.z * d.z;
    let b = o.x * d.x + o.z * d.z;
    let c = o.x * o.x + o.z * o.z - r * r;
    if a < 1e-18 {
        if c > 0.0 {
            return None;
        }
    } else {
        let disc = b * b - a * c;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        t0 = t0.max((-b - s) / a);
        t1 = t1.min((-b + s) / a);
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Interval of `t >= 0` inside a cone along y (apex `+hh`, base radius `r` at `-hh`):
/// the first and last crossings of its boundary (lateral surface or base disc).
#[inline]
fn cone_interval(o: Vec3, d: Vec3, hh: f32, r: f32) -> Option<(f32, f32)> {
    let k = r / (2.0 * hh);
    let k2 = k * k;
    let inside = o.y.abs() <= hh && (o.x * o.x + o.z * o.z) <= k2 * (hh - o.y).powi(2);
    let (mut first, mut last) = (f32::MAX, f32::MIN);
    let mut take = |t: f32| {
        if t >= 0.0 {
            first = first.min(t);
            last = last.max(t);
        }
    };
    // Lateral surface: x^2 + z^2 = k^2 (hh - y)^2 with y in [-hh, hh].
    let w = hh - o.y;
    let a = d.x * d.x + d.z * d.z - k2 * d.y * d.y;
    let b = o.x * d.x + o.z * d.z + k2 * w * d.y;
    let c = o.x * o.x + o.z * o.z - k2 * w * w;
    // A ray entering at the base's rim meets both the side and the base there; f32
    // rounding can put that point a hair outside each (a ray at 0.5 m missed a cone it
    // entered by 4e-8 m below its base): both tests allow a micrometre.
    const RIM: f32 = 1e-6;
    let on_side = |t: f32| (-hh - RIM..=hh + RIM).contains(&(o.y + t * d.y));
    if a.abs() > 1e-12 {
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            for t in [(-b - s) / a, (-b + s) / a] {
                if on_side(t) {
                    take(t);
                }
            }
        }
    } else if b.abs() > 1e-12 {
        let t = -c / (2.0 * b);
        if on_side(t) {
            take(t);
        }
    }
    // Base disc.
    if d.y.abs() > 1e-12 {
        let t = (-hh - o.y) / d.y;
        let p = o + d * t;
        if p.x * p.x + p.z * p.z <= (r + RIM) * (r + RIM) {
            take(t);
        }
    }
    if inside {
        return Some((0.0, last.max(0.0)));
    }
    (first <= last).then_some((first, last))
}

/// Interval of `t >= 0` inside the half-spaces `n . p <= d` (Kay-Kajiya clipping).
#[inline]
fn hull_interval(o: Vec3, d: Vec3, planes: &[(Vec3, f32)]) -> Option<(f32, f32)> {
    let mut t0 = 0.0f32;
    let mut t1 = f32::MAX;
    for (n, off) in planes {
        let nd = n.dot(d);
        let dist = off - n.dot(o);
        if nd.abs() < 1e-12 {
            if dist < 0.0 {
                return None;
            }
        } else {
            let t = dist / nd;
            if nd < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rapier3d::parry::query::Ray;

    fn shapes() -> Vec<Primitive> {
        vec![
            Primitive::Cuboid {
                half_extents: [0.05, 0.02, 0.01],
            },
            Primitive::Ball { radius: 0.03 },
            Primitive::Capsule {
                half_height: 0.04,
                radius: 0.01,
            },
            Primitive::Cylinder {
                half_height: 0.05,
                radius: 0.03,
            },
            Primitive::Cone {
                half_height: 0.03,
                radius: 0.025,
            },
            Primitive::ConvexHull {
                points: vec![
                    [0.0, 0.0, 0.0],
                    [0.06, 0.0, 0.0],
                    [0.0, 0.04, 0.0],
                    [0.0, 0.0, 0.03],
                    [0.05, 0.03, 0.02],
                ],
            },
        ]
    }

    #[test]
    fn normals_on_face_centres() {
        let s = Primitive::Cuboid {
            half_extents: [0.05, 0.02, 0.01],
        }
        .prepare()
        .unwrap();
        assert_eq!(s.normal_at(Vec3::new(0.0, 0.0, 0.01)), Vec3::Z);
        assert_eq!(s.normal_at(Vec3::new(-0.05, 0.001, 0.0)), -Vec3::X);
        let c = Primitive::Cylinder {
            half_height: 0.05,
            radius: 0.03,
        }
        .prepare()
        .unwrap();
        assert!((c.normal_at(Vec3::new(0.0, 0.05, 0.01)) - Vec3::Y).length() < 1e-6);
        assert!((c.normal_at(Vec3::new(0.03, 0.0, 0.0)) - Vec3::X).length() < 1e-6);
        let k = Primitive::Cone {
            half_height: 0.03,
            radius: 0.03,
        }
        .prepare()
        .unwrap();
        assert!((k.normal_at(Vec3::new(0.0, -0.03, 0.01)) + Vec3::Y).length() < 1e-6);
        let n = k.normal_at(Vec3::new(0.015, 0.0, 0.0));
        assert!(n.x > 0.8 && n.y > 0.3, "{n:?}");
    }

    #[test]
    fn bad_dimensions_are_errors() {
        assert!(Primitive::Ball { radius: -1.0 }.prepare().is_err());
        assert!(
            Primitive::Cylinder {
                half_height: f32::NAN,
                radius: 1.0
            }
            .prepare()
            .is_err()
        );
        let flat = Primitive::ConvexHull {
            points: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]],
        };
        assert!(flat.prepare().is_err());
    }

    /// Our entry parameter must be the first point of the solid on the ray (on parry's
    /// surface, outside at every earlier sample), the ray must touch the solid exactly when
    /// we report a hit (parry's distance query between the ray and the shape), and `t`
    /// must equal parry's ray cast for the shapes parry solves analytically (box, ball,
    /// capsule). Parry's GJK ray casts (cylinder, cone, hull) stop within a distance
    /// tolerance of the surface, which was seen to be millimetres beside it and
    /// centimetres along grazing rays, so they are not compared directly.
    fn check_against_parry(prim: &Primitive, origin: Vec3, target: Vec3) -> Result<(), String> {
        let solid = prim.prepare().unwrap();
        let shape = prim.shared_shape().unwrap();
        let dir = (target - origin) * 1.7; // not unit on purpose
        let ours = solid.ray_entry(origin, dir, 10.0);
        // Only the part of the ray near the shape (GJK's tolerance grows with the size of
        // the shapes it compares).
        let tc = -origin.dot(dir) / dir.length_squared();
        let half = 0.15 / dir.length();
        let seg = rapier3d::parry::shape::Segment::new(
            origin + dir * (tc - half).max(0.0),
            origin + dir * (tc + half),
        );
        let gap =
            rapier3d::parry::query::distance(&Pose3::IDENTITY, &*shape, &Pose3::IDENTITY, &seg)
                .map(|d| d.distance)
                .unwrap_or(f32::MAX);
        let analytic = matches!(
            prim,
            Primitive::Cuboid { .. } | Primitive::Ball { .. } | Primitive::Capsule { .. }
        );
        match ours {
            Some(a) => {
                let before = 2e-4 / dir.length();
                let off = shape.distance_to_local_point(origin + dir * a, true);
                if off > 5e-5 {
                    return Err(format!("{prim:?}: hit point {off} m off the surface"));
                }
                for k in 0..256 {
                    let t = (a - before).max(0.0) * k as f32 / 255.0;
                    if solid.contains(origin + dir * t) {
                        return Err(format!("{prim:?}: inside at t = {t} before entry {a}"));
                    }
                }
                if gap > 1e-4 {
                    return Err(format!("{prim:?}: hit at {a} but the ray is {gap} m away"));
                }
                // The exit: on the surface, outside at every later sample.
                let (_, b_out) = solid.ray_interval(origin, dir).unwrap();
                let off = shape.distance_to_local_point(origin + dir * b_out, true);
                if b_out < a || off > 5e-5 {
                    return Err(format!(
                        "{prim:?}: exit {b_out} (entry {a}) {off} m off the surface"
                    ));
                }
                for k in 1..64 {
                    let t = b_out + before + k as f32 * 0.01;
                    if solid.contains(origin + dir * t) {
                        return Err(format!("{prim:?}: inside at t = {t} after exit {b_out}"));
                    }
                }
                if analytic {
                    let b = shape.cast_local_ray(&Ray::new(origin, dir), 10.0, true);
                    if b.is_none_or(|b| (a - b).abs() > 2e-4 / dir.length()) {
                        return Err(format!("{prim:?}: t {a} vs parry {b:?}"));
                    }
                }
                Ok(())
            }
            None if gap < 1e-4 => Ok(()), // grazing
            None => {
                if analytic
                    && shape
                        .cast_local_ray(&Ray::new(origin, dir), 10.0, true)
                        .is_some()
                {
                    return Err(format!("{prim:?}: parry hits, we miss, ray {gap} m away"));
                }
                Ok(())
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]
        #[test]
        fn analytic_rays_match_parry(
            which in 0usize..6,
            th in 0.0f32..std::f32::consts::TAU, ph in 0.05f32..3.09,
            tx in -0.07f32..0.07, ty in -0.07f32..0.07, tz in -0.07f32..0.07,
        ) {
            let prim = &shapes()[which];
            let origin = Vec3::new(ph.sin() * th.cos(), ph.sin() * th.sin(), ph.cos()) * 0.5;
            let target = Vec3::new(tx, ty, tz);
            prop_assert!(check_against_parry(prim, origin, target).is_ok(),
                "{}", check_against_parry(prim, origin, target).unwrap_err());
        }

        #[test]
        fn rays_at_interior_points_always_hit(
            which in 0usize..6,
            th in 0.0f32..std::f32::consts::TAU, ph in 0.05f32..3.09,
            u in 0.0f32..1.0, v in 0.0f32..1.0, w in 0.0f32..1.0,
        ) {
            let prim = &shapes()[which];
            let solid = prim.prepare().unwrap();
            let (lo, hi) = solid.local_aabb();
            let mut target = lo + (hi - lo) * Vec3::new(u, v, w);
            // pull towards an interior point until inside
            let centre = match &solid { Solid::Hull { points, .. } =>
                points.iter().copied().sum::<Vec3>() / points.len() as f32, _ => Vec3::ZERO };
            for _ in 0..40 {
                if solid.contains(target) { break; }
                target = centre + (target - centre) * 0.8;
            }
            prop_assume!(solid.contains(target));
            let origin = Vec3::new(ph.sin() * th.cos(), ph.sin() * th.sin(), ph.cos()) * 0.5;
            let t = solid.ray_entry(origin, target - origin, 2.0);
            // f32 rounding for targets on the surface: allow ~0.3 mm past them.
            prop_assert!(t.is_some() && t.unwrap() <= 1.0 + 5e-4);
            let check = check_against_parry(prim, origin, target);
            prop_assert!(check.is_ok(), "{}", check.unwrap_err());
        }
    }

    #[test]
    fn pose_record_round_trip() {
        let p = Pose3::from_parts(
            Vec3::new(0.1, -0.2, 0.3),
            Quat::from_rotation_z(0.7) * Quat::from_rotation_x(0.2),
        );
        let r = PoseRecord::from_pose(&p);
        let json = serde_json::to_string(&r).unwrap();
        let back: PoseRecord = serde_json::from_str(&json).unwrap();
        assert_eq!(back, r);
        assert!(
            PoseRecord {
                translation: [0.0; 3],
                rotation: [0.0; 4]
            }
            .to_pose()
            .is_err()
        );
    }
}
