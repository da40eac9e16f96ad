//! Top-down parallel-jaw grasps: candidates on each visible object, kept when they are
//! antipodal within the friction cone, fit the gripper, and the open jaws can descend and
//! close without touching anything but the target.
//!
//! The gripper model (world frame, `z` up): two fingers of `finger_thickness` (along the
//! closing direction) x `jaw_size` (across it), hanging `finger_length` below the palm. A
//! grasp is a closing direction `angle` (yaw, radians, in the table plane), a centre, the
//! fingertip height and the opening. It is **kept** when
//! 1. the stretch of the object around the grasp point along the closing line (the whole
//!    chord of a solid object, the wall of a tape or cup) spans
//!    `width <= max_opening - 2 clearance` inside the jaw slab (fingertips up to the
//!    surface point), and more than 2 mm;
//! 2. the grasp is antipodal: on each side, some point the pad touches (within 1.5 mm of
//!    the outermost point) has its surface normal inside the friction cone (half-angle
//!    `atan(friction)`) about the squeezing direction;
//! 3. the open fingers, swept from above the pile down to the fingertip height, touch no
//!    object (the target included) and stay above the table;
//! 4. the space between the fingers holds no other object (nothing lying on top of the
//!    target or beside it would be caught), and the palm does not hit the target.
//!
//! Flat objects (notebook, paper, towel, card; [`PINCH_CLASSES`]) are mostly wider than
//! the gripper in every direction, so these checks give them few grasps or none. They also
//! get **pinch** grasps from an exposed edge, as VMRD labels them ([`pinch`],
//! [`GraspKind::Pinch`]): one finger rests on the sheet's top, the other goes down beside
//! its edge and pushes it. Pinch grasps come from their own random stream, so the grasps
//! of every other object (and the antipodal grasps of flat ones) are unchanged.

use crate::SimError;
use crate::camera::Camera;
use crate::placed::PlacedPile;
use crate::render::{Frame, TABLE};
use mtgrasp_geometry::Point;
pub use pinch::{PINCH_CLASSES, is_pinchable};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::{Pose3, Vec3};
use rapier3d::parry::query::{self, Ray};
use rapier3d::parry::shape::Cuboid;
use serde::{Deserialize, Serialize};

pub mod pinch;

/// The gripper, metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GripperConfig {
    /// Largest opening between the finger pads.
    pub max_opening: f32,
    /// Finger pad size across the closing direction (the rectangle's "height").
    pub jaw_size: f32,
    /// Finger thickness along the closing direction.
    pub finger_thickness: f32,
    /// Finger length below the palm.
    pub finger_length: f32,
    /// Free space left on each side of the object when the jaws are open.
    pub clearance: f32,
    /// How far below the touched surface point the fingertips go first.
    pub grasp_depth: f32,
    /// The deepest the fingertips may go below it when shallower grasps fail.
    pub max_grasp_depth: f32,
    /// Friction coefficient between pad and object (friction cone half-angle = atan).
    pub friction: f32,
    /// Lowest fingertip height above the table.
    pub table_clearance: f32,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            max_opening: 0.10,
            jaw_size: 0.02,
            finger_thickness: 0.008,
            finger_length: 0.05,
            clearance: 0.008,
            grasp_depth: 0.015,
            max_grasp_depth: 0.04,
            friction: 0.5,
            table_clearance: 0.0003,
        }
    }
}

impl GripperConfig {
    /// The paper's Baxter gripper, as the closed-loop bench's robot has it: 75 mm largest
    /// opening, and the fingertips `grasp_depth` (2 cm) below the seen surface and no
    /// deeper (`max_grasp_depth` the same), which is where the robot's fingertips go: a
    /// label's fingers are the robot's. The rest as [`GripperConfig::default`].
    pub fn baxter() -> Self {
        Self {
            max_opening: 0.075,
            grasp_depth: 0.02,
            max_grasp_depth: 0.02,
            ..Self::default()
        }
    }

    /// Checks the dimensions.
    pub fn validate(&self) -> Result<(), SimError> {
        for (name, v) in [
            ("max opening", self.max_opening),
            ("jaw size", self.jaw_size),
            ("finger thickness", self.finger_thickness),
            ("finger length", self.finger_length),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(SimError::invalid(format!(
                    "gripper {name} must be within 0..1 m, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("clearance", self.clearance),
            ("grasp depth", self.grasp_depth),
            ("max grasp depth", self.max_grasp_depth),
            ("friction", self.friction),
            ("table clearance", self.table_clearance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(format!(
                    "gripper {name} must be >= 0, got {v}"
                )));
            }
        }
        if self.max_opening <= 2.0 * self.clearance + 0.002 {
            return Err(SimError::invalid(
                "gripper max opening leaves no room inside the clearance",
            ));
        }
        if self.max_grasp_depth >= self.finger_length || self.grasp_depth > self.max_grasp_depth {
            return Err(SimError::invalid(
                "need grasp depth <= max grasp depth < finger length",
            ));
        }
        Ok(())
    }
}

/// Grasp sampling settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspConfig {
    /// The gripper.
    pub gripper: GripperConfig,
    /// Candidates tried per visible object.
    pub candidates_per_object: u32,
    /// Most positive grasps kept per object.
    pub max_per_object: u32,
    /// Most negative (rejected) grasps kept per object (Cornell `cneg`; 0 = none).
    pub negatives_per_object: u32,
    /// Two kept grasps of an object are distinct if their centres differ by more than this
    /// (metres) or their angles by more than `min_angle_deg`.
    pub min_separation: f32,
    /// See `min_separation`, degrees.
    pub min_angle_deg: f32,
}

impl Default for GraspConfig {
    fn default() -> Self {
        Self {
            gripper: GripperConfig::default(),
            candidates_per_object: 48,
            max_per_object: 10,
            negatives_per_object: 0,
            min_separation: 0.01,
            min_angle_deg: 20.0,
        }
    }
}

impl GraspConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), SimError> {
        self.gripper.validate()?;
        if !(self.min_separation.is_finite() && self.min_separation >= 0.0) {
            return Err(SimError::invalid("grasp separation must be >= 0"));
        }
        if !(0.0..=90.0).contains(&self.min_angle_deg) {
            return Err(SimError::invalid(
                "grasp angle separation must be within 0..90 degrees",
            ));
        }
        Ok(())
    }
}

/// Why a grasp candidate was rejected (or that it was kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// All checks pass.
    Ok,
    /// The jaws close on nothing.
    Missed,
    /// The object is wider than the opening allows (or thinner than 2 mm).
    BadWidth,
    /// The contacts are not antipodal within the friction cone.
    NotAntipodal,
    /// A finger or the palm hits an object (or the table) on the way down.
    FingerCollision,
    /// Another object is between the fingers.
    OtherObjectInHand,
}

/// How the fingers hold the object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraspKind {
    /// Both pads squeeze the object from opposite sides (the default).
    #[default]
    Antipodal,
    /// A flat object pinched at an exposed edge: the pad at `centre - d * opening / 2`
    /// rests on its top, the one at `centre + d * opening / 2` goes down beside the edge
    /// (`centre[2]` is that finger's tip height, `surface_height` the sheet's top at the
    /// edge).
    Pinch,
}

impl GraspKind {
    /// Whether this is [`GraspKind::Antipodal`] (not written to world files, so that
    /// they stay as they were for antipodal grasps).
    pub fn is_antipodal(&self) -> bool {
        *self == GraspKind::Antipodal
    }
}

/// A top-down grasp in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grasp3d {
    /// The object grasped (pile object index).
    pub object: usize,
    /// Centre between the finger pads at fingertip height, metres.
    pub centre: [f32; 3],
    /// Closing direction in the table plane (yaw about world z), radians.
    pub angle: f32,
    /// Opening between the finger pads, metres.
    pub opening: f32,
    /// Extent of the object along the closing line, metres.
    pub width: f32,
    /// Height of the surface seen at the grasp point, metres (used to draw the grasp).
    pub surface_height: f32,
    /// The outcome of the checks.
    pub verdict: Verdict,
    /// Antipodal or pinch (absent in world files for antipodal grasps).
    #[serde(default, skip_serializing_if = "GraspKind::is_antipodal")]
    pub kind: GraspKind,
}

impl Grasp3d {
    /// Unit closing direction.
    pub fn closing_dir(&self) -> Vec3 {
        Vec3::new(self.angle.cos(), self.angle.sin(), 0.0)
    }

    /// The rectangle's corners in pixels, `p0 -> p1` along the opening, projected at the
    /// surface height. `None` if a corner is behind the camera.
    pub fn image_corners(&self, cam: &Camera, jaw: f32) -> Option<[Point; 4]> {
        let d = self.closing_dir() * (self.opening * 0.5);
        let j = Vec3::new(-self.angle.sin(), self.angle.cos(), 0.0) * (jaw * 0.5);
        let c = Vec3::new(self.centre[0], self.centre[1], self.surface_height);
        let world = [c - d - j, c + d - j, c + d + j, c - d + j];
        let mut out = [Point::default(); 4];
        for (o, w) in out.iter_mut().zip(world) {
            let (x, y, _) = cam.project(w)?;
            *o = Point::new(x as f64, y as f64);
        }
        Some(out)
    }
}

/// Hits this close (metres) to the outermost one on a side count as touching the pad (the
/// pads and the object give a little).
const CONTACT_BAND: f32 = 0.0015;

/// Evaluates a grasp of `object` along yaw `angle` through the world point `surface`
/// (a point seen on the object): the fingertips go `grasp_depth` below the surface point,
/// then (if that fails) halfway to `max_grasp_depth`, then `max_grasp_depth` (never below
/// the table clearance); the first depth that passes every check is kept, else the
/// shallowest attempt is returned with its verdict. The grasp's centre is the middle of
/// what the pads hold; where the object's top seen from above there lies more than 1 mm
/// off the surface point, the grasp is evaluated again from that height (its
/// `surface_height`, where the rectangle is drawn and a robot reads the depth).
pub fn evaluate(
    pile: &PlacedPile,
    object: usize,
    surface: Vec3,
    angle: f32,
    g: &GripperConfig,
) -> Grasp3d {
    let depths = [
        g.grasp_depth,
        0.5 * (g.grasp_depth + g.max_grasp_depth),
        g.max_grasp_depth,
    ];
    let mut first: Option<Grasp3d> = None;
    let mut last_tip = f32::NAN;
    for depth in depths {
        let tip = (surface.z - depth).max(g.table_clearance);
        if tip == last_tip {
            break; // already at the table
        }
        last_tip = tip;
        let mut r = evaluate_at(pile, object, surface, angle, tip, g);
        // The candidate's centre moves to the middle of the stretch the pads hold (a
        // tape's wall, a solid's chord), where the camera may see the object higher or
        // lower than at the seen point (a tilted tape's outer face): the grasp is drawn at
        // and descends from the height seen at its centre, as a robot reading the depth
        // there does.
        if r.width > 0.0
            && let Some((seen, o)) = pinch::floor_under(pile, r.centre[0], r.centre[1])
            && o == object
            && (seen - surface.z).abs() > 0.001
        {
            let at = Vec3::new(r.centre[0], r.centre[1], seen);
            let tip = (seen - depth).max(g.table_clearance);
            r = evaluate_at(pile, object, at, angle, tip, g);
        }
        if r.verdict == Verdict::Ok {
            return r;
        }
        first.get_or_insert(r);
    }
    first.unwrap_or_else(|| evaluate_at(pile, object, surface, angle, last_tip, g))
}

/// [`evaluate`] with the fingertips at height `tip`.
fn evaluate_at(
    pile: &PlacedPile,
    object: usize,
    surface: Vec3,
    angle: f32,
    tip: f32,
    g: &GripperConfig,
) -> Grasp3d {
    let d = Vec3::new(angle.cos(), angle.sin(), 0.0);
    let j = Vec3::new(-angle.sin(), angle.cos(), 0.0);
    let mut out = Grasp3d {
        object,
        centre: [surface.x, surface.y, tip],
        angle,
        opening: g.max_opening,
        width: 0.0,
        surface_height: surface.z,
        verdict: Verdict::Missed,
        kind: GraspKind::Antipodal,
    };
    // Probe the jaw slab with rays closing from both sides.
    let reach = g.max_opening + 0.05;
    // Four heights from just above the fingertips to the surface point (or the top of the
    // fingers): the pads touch whatever sticks out most in that span.
    let low = tip + 0.0003;
    let top_probe = ((tip + g.finger_length).min(surface.z + 0.001) - 0.001).max(low);
    let heights = [
        low,
        low + (top_probe - low) / 3.0,
        low + (top_probe - low) * 2.0 / 3.0,
        top_probe,
    ];
    let offsets = [-0.45 * g.jaw_size, 0.0, 0.45 * g.jaw_size];
    let base = Vec3::new(surface.x, surface.y, 0.0);
    // Along each probe line, the stretch of the object that contains the grasp point (a
    // tape's wall, not the whole ring; the whole chord of a solid object): its two ends
    // are where the pads touch. Hits per side: (coordinate along d, outward normal).
    let mut side1: Vec<(f32, Vec3)> = Vec::with_capacity(12);
    let mut side2: Vec<(f32, Vec3)> = Vec::with_capacity(12);
    let parts = pile.object_parts(object);
    let mut spans: Vec<(f32, f32, usize)> = Vec::with_capacity(parts.len());
    for &z in &heights {
        for &s in &offsets {
            let o = base + j * s + Vec3::Z * z - d * reach;
            spans.clear();
            for (k, p) in parts.iter().enumerate() {
                if let Some((a, b)) = p.solid.ray_interval(p.to_local(o), p.inv_rot * d) {
                    spans.push((a - reach, b - reach, k));
                }
            }
            let Some((a, b, ka, kb)) = span_containing_zero(&mut spans) else {
                continue;
            };
            let normal = |k: usize, u: f32| {
                let p = &parts[k];
                p.rot * p.solid.normal_at(p.to_local(o + d * (u + reach)))
            };
            side1.push((a, normal(ka, a)));
            side2.push((b, normal(kb, b)));
        }
    }
    if side1.is_empty() || side2.is_empty() {
        return out;
    }
    let u1 = side1.iter().map(|h| h.0).fold(f32::MAX, f32::min);
    let u2 = side2.iter().map(|h| h.0).fold(f32::MIN, f32::max);
    let width = u2 - u1;
    out.width = width;
    let mid = base + d * ((u1 + u2) * 0.5);
    out.centre = [mid.x, mid.y, tip];
    out.opening = (width + 2.0 * g.clearance).min(g.max_opening);
    if width > g.max_opening - 2.0 * g.clearance || width < 0.002 {
        out.opening = g.max_opening;
        out.verdict = Verdict::BadWidth;
        return out;
    }
    // The pads are planes across d: they touch the hits within CONTACT_BAND of the
    // outermost one on each side; the squeeze is along d, so some touching contact on each
    // side must have its normal within the friction cone about -d (side 1) / +d (side 2).
    let cos_cone = 1.0 / (1.0 + g.friction * g.friction).sqrt();
    let best = |hits: &[(f32, Vec3)], extreme: f32, sign: f32| {
        hits.iter()
            .filter(|h| (h.0 - extreme).abs() <= CONTACT_BAND)
            .map(|h| sign * h.1.dot(d))
            .fold(f32::MIN, f32::max)
    };
    if best(&side1, u1, -1.0) < cos_cone || best(&side2, u2, 1.0) < cos_cone {
        out.verdict = Verdict::NotAntipodal;
        return out;
    }
    out.verdict = collisions(pile, &out, g);
    out
}

/// Merges overlapping `(start, end, part)` spans along a line and returns the merged span
/// containing `0` as `(start, end, part at start, part at end)`.
fn span_containing_zero(spans: &mut [(f32, f32, usize)]) -> Option<(f32, f32, usize, usize)> {
    const TOUCH: f32 = 1e-4;
    spans.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut cur: Option<(f32, f32, usize, usize)> = None;
    for &(a, b, k) in spans.iter() {
        cur = match cur {
            Some(c) if a <= c.1 + TOUCH => Some(if b > c.1 { (c.0, b, c.2, k) } else { c }),
            Some(c) if c.0 <= TOUCH && c.1 >= -TOUCH => return Some(c),
            _ => Some((a, b, k, k)),
        };
    }
    cur.filter(|c| c.0 <= TOUCH && c.1 >= -TOUCH)
}

/// The gripper's boxes for a grasp: `(finger 1, finger 2, between the fingers, palm)`, each
/// as `(pose, half extents)`. The fingers and the space between them run from the
/// fingertips up to `top`; the palm is the part of the space between them above the
/// finger length.
pub(crate) fn gripper_boxes(g3: &Grasp3d, g: &GripperConfig, top: f32) -> [(Pose3, Vec3); 4] {
    let d = g3.closing_dir();
    let rot = Quat::from_rotation_z(g3.angle);
    let tip = g3.centre[2];
    let c = Vec3::new(g3.centre[0], g3.centre[1], 0.0);
    let top = top.max(tip + g.finger_length + 0.01);
    let span = |lo: f32, hi: f32| ((lo + hi) * 0.5, (hi - lo) * 0.5);
    let (zf, hf) = span(tip, top);
    let off = g3.opening * 0.5 + g.finger_thickness * 0.5;
    let finger_half = Vec3::new(g.finger_thickness * 0.5, g.jaw_size * 0.5, hf);
    let (zi, hi) = span(tip, tip + g.finger_length);
    let (zp, hp) = span(tip + g.finger_length, top);
    let inner_half = Vec3::new(g3.opening * 0.5, g.jaw_size * 0.5, hi);
    let palm_half = Vec3::new(g3.opening * 0.5, g.jaw_size * 0.5, hp);
    let at = |p: Vec3| Pose3::from_parts(p, rot);
    [
        (at(c - d * off + Vec3::Z * zf), finger_half),
        (at(c + d * off + Vec3::Z * zf), finger_half),
        (at(c + Vec3::Z * zi), inner_half),
        (at(c + Vec3::Z * zp), palm_half),
    ]
}

/// Checks 3 and 4 of the module doc with parry intersection tests.
fn collisions(pile: &PlacedPile, g3: &Grasp3d, g: &GripperConfig) -> Verdict {
    if g3.centre[2] < g.table_clearance * 0.999 {
        return Verdict::FingerCollision;
    }
    boxes_clear(pile, g3.object, &gripper_boxes(g3, g, pile.top() + 0.01))
}

/// Whether the gripper's boxes (`[finger, finger, between the fingers, palm]`, as
/// [`gripper_boxes`] and the pinch's boxes give them) are free: the fingers and the palm
/// must miss every part, the space between the fingers everything but `object`. Parry
/// intersection tests after a bounding-sphere-versus-box rejection.
pub(crate) fn boxes_clear(pile: &PlacedPile, object: usize, boxes: &[(Pose3, Vec3); 4]) -> Verdict {
    for (k, (pose, half)) in boxes.iter().enumerate() {
        let cub = Cuboid::new(*half);
        let r = half.length();
        for part in &pile.parts {
            if k == 2 && part.object == object {
                continue;
            }
            let c = pose.translation;
            if c.cmplt(part.aabb.0 - Vec3::splat(r)).any()
                || c.cmpgt(part.aabb.1 + Vec3::splat(r)).any()
            {
                continue;
            }
            if query::intersection_test(pose, &cub, &part.pose, &*part.shape)
                .is_ok_and(|i| i.intersecting)
            {
                return if k == 2 {
                    Verdict::OtherObjectInHand
                } else {
                    Verdict::FingerCollision
                };
            }
        }
    }
    Verdict::Ok
}

/// Re-checks a kept grasp independently of [`evaluate`], from its stored fields only and
/// with parry's own queries: the opening fits the gripper and holds the object's width;
/// closing from each open pad (parry ray casts, GJK for curved shapes) meets the object
/// inside the opening; the fingers, the palm and the space between the fingers are free
/// (parry intersection tests against every part, no pre-filter). Returns what fails.
pub fn verify(pile: &PlacedPile, g3: &Grasp3d, g: &GripperConfig) -> Verdict {
    if g3.kind == GraspKind::Pinch {
        return pinch::verify(pile, g3, g);
    }
    let d = g3.closing_dir();
    let c = Vec3::from_array(g3.centre);
    if !(g3.opening <= g.max_opening + 1e-6 && g3.opening >= g3.width && g3.width > 0.0) {
        return Verdict::BadWidth;
    }
    let half = g3.opening * 0.5;
    let top = (g3.surface_height - 0.0005)
        .min(c.z + g.finger_length)
        .max(c.z + 0.0005);
    let meets = |from: Vec3, dir: Vec3| {
        pile.object_parts(g3.object).iter().any(|part| {
            part.shape
                .cast_ray(&part.pose, &Ray::new(from, dir), g3.opening, true)
                .is_some()
        })
    };
    let closes = |sign: f32| {
        [c.z + 0.0005, 0.5 * (c.z + top), top].iter().any(|&z| {
            let pad = Vec3::new(c.x, c.y, z) - d * (sign * half);
            meets(pad, d * sign)
        })
    };
    if !(closes(1.0) && closes(-1.0)) {
        return Verdict::Missed;
    }
    let top = pile.top() + 0.01;
    for (k, (pose, half)) in gripper_boxes(g3, g, top).iter().enumerate() {
        let cub = Cuboid::new(*half);
        for part in &pile.parts {
            if k == 2 && part.object == g3.object {
                continue;
            }
            if let Ok(i) = query::intersection_test(pose, &cub, &part.pose, &*part.shape)
                && i.intersecting
            {
                return if k == 2 {
                    Verdict::OtherObjectInHand
                } else {
                    Verdict::FingerCollision
                };
            }
        }
    }
    Verdict::Ok
}

/// Samples grasps on every annotated object. Returns the kept positives and, when asked,
/// some negatives (rejected candidates that touched the object), in a deterministic order.
pub fn sample_grasps(
    pile: &PlacedPile,
    frame: &Frame,
    camera: &Camera,
    annotated: &[bool],
    cfg: &GraspConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<Grasp3d> {
    let w = frame.width as usize;
    let n = pile.models.len();
    let mut pixels: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, &id) in frame.instance.iter().enumerate() {
        if id != TABLE {
            pixels[id as usize - 1].push(i as u32);
        }
    }
    let pix = camera.pixel_to_world_dir();
    let centre = camera.centre();
    let world_of = |i: u32| {
        let (x, y) = ((i as usize % w) as f32, (i as usize / w) as f32);
        centre + pix * Vec3::new(x, y, 1.0) * frame.depth[i as usize]
    };
    let min_angle = cfg.min_angle_deg.to_radians();
    // Pinch grasps draw from their own stream of the same generator, so that the
    // antipodal grasps (and every non-flat object's labels) do not change.
    let mut pinch_rng = rng.clone();
    pinch_rng.set_stream(pinch::PINCH_STREAM);
    let mut out = Vec::new();
    for (o, px) in pixels.iter().enumerate() {
        if !annotated.get(o).copied().unwrap_or(false) || px.is_empty() {
            continue;
        }
        // Principal axis of the visible part (world xy), to favour grasps across it.
        let pts: Vec<Vec3> = px
            .iter()
            .step_by((px.len() / 200).max(1))
            .map(|&i| world_of(i))
            .collect();
        let mean = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
        let (mut sxx, mut sxy, mut syy) = (0.0f32, 0.0f32, 0.0f32);
        for p in &pts {
            let q = *p - mean;
            sxx += q.x * q.x;
            sxy += q.x * q.y;
            syy += q.y * q.y;
        }
        let major = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let mut kept: Vec<Grasp3d> = Vec::new();
        let mut negatives = 0u32;
        for _ in 0..cfg.candidates_per_object {
            if kept.len() as u32 >= cfg.max_per_object {
                break;
            }
            let i = px[rng.random_range(0..px.len())];
            let angle = if rng.random_bool(0.5) {
                major + std::f32::consts::FRAC_PI_2 + rng.random_range(-0.26..0.26)
            } else {
                rng.random_range(0.0..std::f32::consts::PI)
            };
            let surface = world_of(i);
            let g3 = evaluate(pile, o, surface, angle, &cfg.gripper);
            let inside = g3
                .image_corners(camera, cfg.gripper.jaw_size)
                .is_some_and(|c| {
                    c.iter().all(|p| {
                        p.x >= 0.0
                            && p.y >= 0.0
                            && p.x <= frame.width as f64 - 1.0
                            && p.y <= frame.height as f64 - 1.0
                    })
                });
            if !inside {
                continue;
            }
            match g3.verdict {
                Verdict::Ok => {
                    let dup = kept.iter().any(|k| {
                        let dc = Vec3::from_array(k.centre) - Vec3::from_array(g3.centre);
                        let da = crate::grasp::angle_mod_pi(k.angle - g3.angle);
                        dc.truncate().length() < cfg.min_separation && da < min_angle
                    });
                    if !dup {
                        kept.push(g3);
                    }
                }
                Verdict::Missed => {}
                _ => {
                    if negatives < cfg.negatives_per_object {
                        negatives += 1;
                        out.push(g3);
                    }
                }
            }
        }
        out.extend(kept);
        if is_pinchable(&pile.models[o]) {
            out.extend(pinch::sample(
                pile,
                frame,
                camera,
                o,
                px,
                cfg,
                &mut pinch_rng,
            ));
        }
    }
    out
}

/// `|a|` folded into `[0, pi/2]` (difference of two pi-periodic angles).
pub fn angle_mod_pi(a: f32) -> f32 {
    let r = a.rem_euclid(std::f32::consts::PI);
    r.min(std::f32::consts::PI - r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::library::{ObjectModel, Part};
    use crate::shapes::{PoseRecord, Primitive};
    use crate::test_support::block;

    #[test]
    fn a_box_is_grasped_across_its_short_side_only() {
        let models = vec![block(0.08, 0.02, 0.02)];
        let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, 0.02))];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        let g = GripperConfig::default();
        let top = Vec3::new(0.0, 0.0, 0.04);
        let across = evaluate(&pile, 0, top, std::f32::consts::FRAC_PI_2, &g);
        assert_eq!(across.verdict, Verdict::Ok, "{across:?}");
        assert!((across.width - 0.04).abs() < 1e-4);
        assert!((across.opening - (0.04 + 2.0 * g.clearance)).abs() < 1e-4);
        assert_eq!(verify(&pile, &across, &g), Verdict::Ok);
        let along = evaluate(&pile, 0, top, 0.0, &g);
        assert_eq!(along.verdict, Verdict::BadWidth);
        // 45 degrees across a box corner region: contacts on faces at 45 degrees to the
        // closing line, outside a 26.6 degree friction cone.
        let diag = evaluate(&pile, 0, Vec3::new(0.06, 0.0, 0.04), 0.8, &g);
        assert_ne!(diag.verdict, Verdict::Ok);
    }

    #[test]
    fn an_object_on_top_blocks_the_grasp_below_it() {
        let models = vec![block(0.05, 0.02, 0.02), block(0.01, 0.05, 0.01)];
        let poses = vec![
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.02)),
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.0505)),
        ];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        let g = GripperConfig::default();
        let under = evaluate(
            &pile,
            0,
            Vec3::new(0.0, 0.0, 0.04),
            std::f32::consts::FRAC_PI_2,
            &g,
        );
        assert_ne!(under.verdict, Verdict::Ok);
        // Away from the object on top, the same grasp is fine.
        let aside = evaluate(
            &pile,
            0,
            Vec3::new(0.04, 0.0, 0.04),
            std::f32::consts::FRAC_PI_2,
            &g,
        );
        assert_eq!(aside.verdict, Verdict::Ok, "{aside:?}");
        // The object on top can itself be grasped across its short side.
        let top = evaluate(&pile, 1, Vec3::new(0.0, 0.03, 0.06), 0.0, &g);
        assert_eq!(top.verdict, Verdict::Ok, "{top:?}");
    }

    #[test]
    fn a_tape_is_grasped_across_its_wall_with_a_finger_in_the_hole() {
        let mut b = crate::library::generate(14, &mut crate::rng::pile_rng(1, 1, 0, 0)).unwrap();
        // A ring lying flat: 12 segments, outer radius from the model.
        let (lo, hi) = b.local_aabb();
        b.parts.truncate(12); // the outer ring only: a wide hole in the middle
        let models = vec![b];
        let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z))];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        let outer = hi.x;
        let g = GripperConfig::default();
        // On top of the wall at +x, closing radially.
        let wall = pile
            .ray_object(0, Vec3::new(outer - 0.003, 0.0, 1.0), -Vec3::Z, 2.0)
            .map(|(t, _)| Vec3::new(outer - 0.003, 0.0, 1.0 - t))
            .unwrap();
        let r = evaluate(&pile, 0, wall, 0.0, &g);
        assert_eq!(r.verdict, Verdict::Ok, "{r:?}");
        assert!(r.width < 0.03, "the wall, not the whole ring: {}", r.width);
        assert_eq!(verify(&pile, &r, &g), Verdict::Ok);
        // The same grasp with a too small opening, or moved onto the wall, fails the check.
        let tight = Grasp3d {
            opening: r.width * 0.5,
            ..r.clone()
        };
        assert_eq!(verify(&pile, &tight, &g), Verdict::BadWidth);
        let moved = Grasp3d {
            centre: [r.centre[0] - r.opening * 0.5, r.centre[1], r.centre[2]],
            ..r.clone()
        };
        assert_ne!(verify(&pile, &moved, &g), Verdict::Ok);
    }

    #[test]
    fn a_ball_is_antipodal_at_its_equator_only() {
        let ball = ObjectModel {
            parts: vec![Part {
                primitive: Primitive::Ball { radius: 0.03 },
                pose: PoseRecord::IDENTITY,
                material: 0,
            }],
            ..block(0.01, 0.01, 0.01)
        };
        let models = vec![ball];
        let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, 0.03))];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        let g = GripperConfig {
            grasp_depth: 0.03,
            max_grasp_depth: 0.03,
            ..GripperConfig::default()
        };
        let ok = evaluate(&pile, 0, Vec3::new(0.0, 0.0, 0.06), 0.3, &g);
        assert_eq!(ok.verdict, Verdict::Ok, "{ok:?}");
        let shallow = GripperConfig {
            grasp_depth: 0.005,
            max_grasp_depth: 0.005,
            ..g
        };
        let bad = evaluate(&pile, 0, Vec3::new(0.0, 0.0, 0.06), 0.3, &shallow);
        assert_eq!(bad.verdict, Verdict::NotAntipodal, "{bad:?}");
    }

    #[test]
    fn kept_grasps_are_drawn_at_the_height_seen_at_their_centre() {
        // A candidate's centre moves to the middle of what the pads hold; the rectangle is
        // drawn (and a robot reads the depth) there, so its surface height is the top of
        // the object seen from above at the centre, not at the sampled pixel (a tilted
        // tape's outer face lies centimetres lower than its rim).
        use crate::{PileConfig, PileKind, generate_pile};
        let mut checked = 0;
        for (kind, index) in [(PileKind::Stacking, 3), (PileKind::Cluttered, 4)] {
            let cfg = PileConfig {
                kind,
                objects: (4, 4),
                ..PileConfig::default()
            };
            let pile = generate_pile(&cfg, 5, index).unwrap();
            let models = pile.state.models();
            let placed = PlacedPile::new(&models, &pile.state.poses().unwrap()).unwrap();
            for g3 in pile.state.positive_grasps() {
                if g3.kind != GraspKind::Antipodal {
                    continue;
                }
                let (seen, o) = pinch::floor_under(&placed, g3.centre[0], g3.centre[1]).unwrap();
                if o != g3.object {
                    continue; // the centre lies over a gap (a ring's hole)
                }
                assert!(
                    (seen - g3.surface_height).abs() <= 0.0011,
                    "{g3:?}: seen at {seen}"
                );
                checked += 1;
            }
        }
        assert!(checked >= 10, "{checked}");
    }
}
