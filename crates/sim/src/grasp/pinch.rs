//! Pinch grasps of flat objects (notebook, paper, towel, card) from an exposed edge, as
//! VMRD labels them.
//!
//! A sheet wider than the gripper cannot be squeezed across; a robot takes it by its edge.
//! The grasp (world frame, `z` up) is a closing direction `d`, horizontal, pointing out of
//! the sheet across the edge. The **inner** pad lands on the sheet's top `bite` inside
//! the edge; the **outer** pad goes down `outer_gap` beyond the edge to `grasp_depth`
//! below the sheet's top there (where a robot reading the depth at the rectangle sends
//! its tips), or to just above what lies under it if that is higher, then closing pushes
//! the edge into the fingers. A candidate at an edge pixel (an object pixel next to a
//! table pixel: the edge is seen and free) is kept when
//! 0. the sheet's top is tilted at most [`MAX_PINCH_TILT`] (the inner pad stays on it
//!    while the fingers close);
//! 1. the outer finger, swept from above the pile down to its tip, touches nothing, and
//!    its tip is below the middle of the sheet's edge;
//! 2. the inner pad's footprint sees the sheet first from above, and the inner finger
//!    swept down to the sheet's top touches nothing;
//! 3. the space between the pads holds nothing but the sheet, and the palm is free.
//!
//! The rectangle's opening is `bite + outer_gap` (the distance between the pads), its
//! centre between them; [`super::Grasp3d::surface_height`] is the sheet's top at its edge,
//! where the camera sees the rectangle. A sheet often lies tilted on what it covers, so
//! the pads' footprints are sampled, not only their middles: the inner pad rests on the
//! highest point under it (where a guarded descent stops), and the palm stays above the
//! highest point between the pads.

use super::{Grasp3d, GraspConfig, GraspKind, GripperConfig, Verdict, angle_mod_pi};
use crate::camera::Camera;
use crate::library::ObjectModel;
use crate::placed::PlacedPile;
use crate::render::{Frame, TABLE};
use mtgrasp_data::VMRD_CLASSES;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::{Pose3, Vec3};

/// The classes that get pinch grasps.
pub const PINCH_CLASSES: [&str; 4] = ["notebook", "paper", "towel", "card"];

/// The random stream of the pinch sampler (see `sample_grasps`).
pub(super) const PINCH_STREAM: u64 = 0x9e37_79b9;

/// How far inside the edge the inner pad lands, metres.
pub const PINCH_BITE: f32 = 0.015;
/// How far beyond the edge the outer pad goes down, metres.
pub const PINCH_OUTER_GAP: f32 = 0.008;
/// The steepest sheet (its top's tilt from horizontal, radians) pinched.
pub const MAX_PINCH_TILT: f32 = 40.0 * std::f32::consts::PI / 180.0;
/// Most pinch grasps kept per object.
const MAX_PINCHES: usize = 6;

/// Whether objects of this model's class are pinched at their edges.
pub fn is_pinchable(model: &ObjectModel) -> bool {
    PINCH_CLASSES.contains(&VMRD_CLASSES[model.class])
}

/// The highest surface under the point `(x, y)` of any object (`None` = the table).
pub(crate) fn floor_under(pile: &PlacedPile, x: f32, y: f32) -> Option<(f32, usize)> {
    let top = pile.top() + 0.05;
    let o = Vec3::new(x, y, top);
    let mut best: Option<(f32, usize)> = None;
    for p in &pile.parts {
        if x < p.aabb.0.x || x > p.aabb.1.x || y < p.aabb.0.y || y > p.aabb.1.y {
            continue;
        }
        if let Some((t, _)) = p.ray(o, -Vec3::Z, top + 1.0) {
            let z = top - t;
            if best.is_none_or(|b| z > b.0) {
                best = Some((z, p.object));
            }
        }
    }
    best
}

/// The highest surface under the footprint of a pad centred at `(c.x, c.y)`, `half_along`
/// along the horizontal unit `along` and `half_across` across it (`None`: nothing under
/// it). Sampled on a 3 x 5 grid with the corners, so a tilted flat face (the highest point
/// of a plane over a rectangle is a corner) is met where a guarded pad would meet it, not
/// only under the pad's middle.
fn highest_under(
    pile: &PlacedPile,
    c: Vec3,
    along: Vec3,
    half_along: f32,
    half_across: f32,
) -> Option<(f32, usize)> {
    let across = Vec3::Z.cross(along);
    let mut best: Option<(f32, usize)> = None;
    for i in 0..3 {
        for j in 0..5 {
            let a = (i as f32 - 1.0) * half_along;
            let b = (j as f32 * 0.5 - 1.0) * half_across;
            let q = c + along * a + across * b;
            if let Some(f) = floor_under(pile, q.x, q.y)
                && best.is_none_or(|b| f.0 > b.0)
            {
                best = Some(f);
            }
        }
    }
    best
}

/// [`highest_under`] a finger pad at `at` of a gripper closing along `d`.
fn under_pad(pile: &PlacedPile, at: Vec3, d: Vec3, g: &GripperConfig) -> Option<(f32, usize)> {
    highest_under(pile, at, d, 0.5 * g.finger_thickness, 0.5 * g.jaw_size)
}

/// The pinch at the edge of `object` nearest the seen surface point `surface`, checked
/// (see the module doc).
pub fn evaluate(pile: &PlacedPile, object: usize, surface: Vec3, g: &GripperConfig) -> Grasp3d {
    let pose = pile.poses[object];
    let (lo, hi) = pile.models[object].local_aabb();
    let p = pose.inverse_transform_point(surface);
    // The nearest side face of the sheet, in its own frame (flat objects are boxes).
    let (fx, sx) = if p.x >= 0.0 {
        (hi.x - p.x, 1.0)
    } else {
        (p.x - lo.x, -1.0)
    };
    let (fy, sy) = if p.y >= 0.0 {
        (hi.y - p.y, 1.0)
    } else {
        (p.y - lo.y, -1.0)
    };
    let (local_n, edge_local) = if fx <= fy {
        (
            Vec3::new(sx, 0.0, 0.0),
            Vec3::new(if sx > 0.0 { hi.x } else { lo.x }, p.y, p.z),
        )
    } else {
        (
            Vec3::new(0.0, sy, 0.0),
            Vec3::new(p.x, if sy > 0.0 { hi.y } else { lo.y }, p.z),
        )
    };
    let n = (pose.rotation * local_n).with_z(0.0).normalize_or_zero();
    let edge = pose.transform_point(edge_local);
    let angle = n.y.atan2(n.x);
    let opening = PINCH_BITE + PINCH_OUTER_GAP;
    let centre = edge + n * (0.5 * (PINCH_OUTER_GAP - PINCH_BITE));
    let mut out = Grasp3d {
        object,
        centre: [centre.x, centre.y, 0.0],
        angle,
        opening,
        width: PINCH_BITE,
        // The sheet's top at its edge: where the camera sees the rectangle (a tilted
        // sheet's top under the inner pad may lie higher or lower).
        surface_height: edge.z,
        verdict: Verdict::Missed,
        kind: GraspKind::Pinch,
    };
    if n == Vec3::ZERO {
        return out;
    }
    // The inner pad rests on the sheet's top while the fingers close and slide over it:
    // on a sheet tilted more than MAX_PINCH_TILT it does not stay (a guarded, compliant
    // finger slips off a steep top, and the executor's pinch needs it resting there).
    if (pose.rotation * Vec3::Z).z.abs() < MAX_PINCH_TILT.cos() {
        out.verdict = Verdict::NotAntipodal;
        return out;
    }
    let thickness = hi.z - lo.z;
    // The inner pad's landing point: the sheet must be what it meets first.
    let inner = edge - n * (PINCH_BITE + 0.5 * g.finger_thickness);
    let Some((rest, hit)) = under_pad(pile, inner, n, g) else {
        return out;
    };
    if hit != object {
        out.verdict = Verdict::FingerCollision;
        return out;
    }
    let outer = edge + n * (PINCH_OUTER_GAP + 0.5 * g.finger_thickness);
    let below = under_pad(pile, outer, n, g).map_or(0.0, |f| f.0);
    // The tips go `grasp_depth` below the sheet's top at the edge (where the camera sees
    // the rectangle), or stop on what lies under the outer pad.
    let tip = (edge.z - g.grasp_depth).max(below.max(0.0) + g.table_clearance.max(0.0003));
    out.centre[2] = tip;
    if tip > rest - 0.5 * thickness.max(0.002) {
        out.verdict = Verdict::FingerCollision;
        return out;
    }
    if opening > g.max_opening {
        out.verdict = Verdict::BadWidth;
        return out;
    }
    out.verdict = collisions(pile, &out, g, rest);
    out
}

/// The gripper's boxes of a pinch: `(inner finger, outer finger, between, palm)`, each as
/// `(pose, half extents)`.
/// `rest` is the highest point under the inner pad (where its guarded descent stops),
/// `between` the highest point between the pads (the palm stays above both).
fn pinch_boxes(
    g3: &Grasp3d,
    g: &GripperConfig,
    top: f32,
    rest: f32,
    between: f32,
) -> [(Pose3, Vec3); 4] {
    let d = g3.closing_dir();
    let rot = Quat::from_rotation_z(g3.angle);
    let tip = g3.centre[2];
    let rest = rest + 0.0005;
    let c = Vec3::new(g3.centre[0], g3.centre[1], 0.0);
    let top = top.max(tip + g.finger_length + 0.01);
    let span = |lo: f32, hi: f32| ((lo + hi) * 0.5, ((hi - lo) * 0.5).max(1e-4));
    let off = g3.opening * 0.5 + g.finger_thickness * 0.5;
    let (zi, hi_) = span(rest, top);
    let (zo, ho) = span(tip, top);
    let palm_from = (tip + g.finger_length).max(rest.max(between) + 0.005);
    let (zb, hb) = span(tip, palm_from);
    let (zp, hp) = span(palm_from, top);
    let at = |p: Vec3| Pose3::from_parts(p, rot);
    let finger = |h: f32| Vec3::new(g.finger_thickness * 0.5, g.jaw_size * 0.5, h);
    let slab = |h: f32| Vec3::new(g3.opening * 0.5, g.jaw_size * 0.5, h);
    [
        (at(c - d * off + Vec3::Z * zi), finger(hi_)),
        (at(c + d * off + Vec3::Z * zo), finger(ho)),
        (at(c + Vec3::Z * zb), slab(hb)),
        (at(c + Vec3::Z * zp), slab(hp)),
    ]
}

/// Checks 1-3 of the module doc with parry intersection tests; `rest` is the highest
/// point under the inner pad ([`under_pad`]), where its guarded descent stops.
fn collisions(pile: &PlacedPile, g3: &Grasp3d, g: &GripperConfig, rest: f32) -> Verdict {
    // The sheet may also rise between the pads (an edge lying lower than the sheet's
    // middle): the palm stays above it there too.
    let c = Vec3::from_array(g3.centre);
    let between = highest_under(
        pile,
        c,
        g3.closing_dir(),
        0.5 * g3.opening,
        0.5 * g.jaw_size,
    )
    .map_or(0.0, |f| f.0);
    super::boxes_clear(
        pile,
        g3.object,
        &pinch_boxes(g3, g, pile.top() + 0.01, rest, between),
    )
}

/// Re-checks a kept pinch from its stored fields: it fits the gripper, the sheet is under
/// the inner pad, and the fingers, the space between them and the palm are free.
pub fn verify(pile: &PlacedPile, g3: &Grasp3d, g: &GripperConfig) -> Verdict {
    if !(g3.opening <= g.max_opening + 1e-6 && g3.opening > 0.0) {
        return Verdict::BadWidth;
    }
    let d = g3.closing_dir();
    let inner = Vec3::from_array(g3.centre) - d * (0.5 * (g3.opening + g.finger_thickness));
    match floor_under(pile, inner.x, inner.y) {
        Some((_, o)) if o == g3.object => {}
        _ => return Verdict::Missed,
    }
    let rest = under_pad(pile, inner, d, g).map_or(0.0, |f| f.0);
    collisions(pile, g3, g, rest)
}

/// Pinch candidates at the free edges of object `object` (`pixels`: its visible pixels),
/// kept as the module doc says, distinct by [`GraspConfig::min_separation`] and
/// `min_angle_deg`, at most 6, deterministic for `rng`.
pub(super) fn sample(
    pile: &PlacedPile,
    frame: &Frame,
    camera: &Camera,
    object: usize,
    pixels: &[u32],
    cfg: &GraspConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<Grasp3d> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let is_table = |x: usize, y: usize| frame.instance[y * w + x] == TABLE;
    let edges: Vec<u32> = pixels
        .iter()
        .copied()
        .filter(|&i| {
            let (x, y) = (i as usize % w, i as usize / w);
            x > 0
                && y > 0
                && x + 1 < w
                && y + 1 < h
                && (is_table(x - 1, y)
                    || is_table(x + 1, y)
                    || is_table(x, y - 1)
                    || is_table(x, y + 1))
        })
        .collect();
    if edges.is_empty() {
        return Vec::new();
    }
    let pix = camera.pixel_to_world_dir();
    let centre = camera.centre();
    let min_angle = cfg.min_angle_deg.to_radians();
    let mut kept: Vec<Grasp3d> = Vec::new();
    for _ in 0..cfg.candidates_per_object.min(256) {
        if kept.len() >= MAX_PINCHES {
            break;
        }
        let i = edges[rng.random_range(0..edges.len())];
        let (x, y) = ((i as usize % w) as f32, (i as usize / w) as f32);
        let surface = centre + pix * Vec3::new(x, y, 1.0) * frame.depth[i as usize];
        let g3 = evaluate(pile, object, surface, &cfg.gripper);
        if g3.verdict != Verdict::Ok {
            continue;
        }
        let inside = g3
            .image_corners(camera, cfg.gripper.jaw_size)
            .is_some_and(|c| {
                c.iter().all(|p| {
                    p.x >= 0.0 && p.y >= 0.0 && p.x <= w as f64 - 1.0 && p.y <= h as f64 - 1.0
                })
            });
        let dup = kept.iter().any(|k| {
            let dc = Vec3::from_array(k.centre) - Vec3::from_array(g3.centre);
            dc.truncate().length() < cfg.min_separation.max(0.02)
                && angle_mod_pi(k.angle - g3.angle) < min_angle
        });
        if inside && !dup {
            kept.push(g3);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::notebook;

    #[test]
    fn a_notebook_lying_flat_is_pinched_at_its_edge_only() {
        let m = notebook();
        let (lo, hi) = m.local_aabb();
        let models = vec![m];
        let poses = vec![Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z))];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        let g = GripperConfig {
            max_opening: 0.075,
            ..GripperConfig::default()
        };
        let top = hi.z - lo.z;
        // Near the +y edge.
        let s = Vec3::new(0.0, hi.y - 0.004, top);
        let p = evaluate(&pile, 0, s, &g);
        assert_eq!(p.verdict, Verdict::Ok, "{p:?}");
        assert!(
            (p.angle - std::f32::consts::FRAC_PI_2).abs() < 1e-3,
            "{}",
            p.angle
        );
        // The outer finger goes `grasp_depth` below the top at the edge (the table first,
        // for a thin sheet).
        let tip = (top - g.grasp_depth).max(g.table_clearance.max(0.0003));
        assert!((p.centre[2] - tip).abs() < 1e-4 && (p.surface_height - top).abs() < 1e-3);
        assert_eq!(verify(&pile, &p, &g), Verdict::Ok);
        // With a block standing just beyond that edge, the outer finger hits it.
        let mut models = models.clone();
        models.push(crate::test_support::block(0.02, 0.02, 0.02));
        let poses = vec![
            poses[0],
            Pose3::from_translation(Vec3::new(0.0, hi.y + 0.025, 0.02)),
        ];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        assert_ne!(evaluate(&pile, 0, s, &g).verdict, Verdict::Ok);
    }

    #[test]
    fn a_raised_sheet_is_pinched_grasp_depth_below_its_edge_and_a_steep_one_not_at_all() {
        // A notebook lying on a 6 cm block that is smaller than it: its +y edge overhangs
        // the table. The outer finger goes `grasp_depth` below the sheet's top there (as a
        // robot descending from the seen surface does), not down to the table.
        let m = notebook();
        let (lo, hi) = m.local_aabb();
        let block = crate::test_support::block(0.02, 0.02, 0.03);
        let models = vec![m, block];
        let lift = 0.06 - lo.z;
        let g = GripperConfig {
            max_opening: 0.075,
            ..GripperConfig::default()
        };
        let at = |tilt: f32| {
            let poses = vec![
                Pose3::from_parts(Vec3::new(0.0, 0.0, lift), Quat::from_rotation_x(tilt)),
                Pose3::from_translation(Vec3::new(0.0, 0.0, 0.03)),
            ];
            let pile = PlacedPile::new(&models, &poses).unwrap();
            let s = poses[0].transform_point(Vec3::new(0.0, hi.y - 0.004, hi.z));
            evaluate(&pile, 0, s, &g)
        };
        let flat = at(0.0);
        assert_eq!(flat.verdict, Verdict::Ok, "{flat:?}");
        assert!(
            (flat.centre[2] - (flat.surface_height - g.grasp_depth)).abs() < 1e-4,
            "{flat:?}"
        );
        // Tilted 50 deg about its long axis, the inner pad would slide off its top.
        assert_eq!(at(50f32.to_radians()).verdict, Verdict::NotAntipodal);
    }
}
