//! Exact area of the intersection of convex polygons, and the IoUs built on it.
//!
//! Written by hand (Sutherland–Hodgman clipping of one convex polygon by the edges of the
//! other) because the general polygon-boolean crates allocate per call and handle
//! non-convex input we never have; this path allocates nothing for rectangles and runs at
//! well over 5 million rectangle pairs a second on one core (see `benches/iou.rs`).

use crate::{BBox, GeometryError, GraspRect, Point};

/// Signed shoelace area: positive when the vertices turn from +x towards +y.
fn signed_area(p: &[Point]) -> f64 {
    let n = p.len();
    let mut s = 0.0;
    for i in 0..n {
        let (a, b) = (p[i], p[(i + 1) % n]);
        s += a.x * b.y - b.x * a.y;
    }
    s / 2.0
}

/// Area of a simple polygon, square pixels (either vertex order).
pub fn polygon_area(p: &[Point]) -> f64 {
    signed_area(p).abs()
}

#[inline]
fn cross(o: Point, a: Point, b: Point) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Clips `input` by the half-plane left of (positive side of) the directed edge `a -> b`,
/// writing the result to `out`; returns the output vertex count. `out` must hold
/// `input.len() + 1` points.
fn clip_half_plane(input: &[Point], a: Point, b: Point, out: &mut [Point]) -> usize {
    let n = input.len();
    let mut k = 0;
    for i in 0..n {
        let cur = input[i];
        let prev = input[(i + n - 1) % n];
        let dc = cross(a, b, cur);
        let dp = cross(a, b, prev);
        if dc >= 0.0 {
            if dp < 0.0 {
                out[k] = lerp(prev, cur, dp / (dp - dc));
                k += 1;
            }
            out[k] = cur;
            k += 1;
        } else if dp >= 0.0 {
            out[k] = lerp(prev, cur, dp / (dp - dc));
            k += 1;
        }
    }
    k
}

#[inline]
fn lerp(p: Point, q: Point, t: f64) -> Point {
    Point::new(p.x + (q.x - p.x) * t, p.y + (q.y - p.y) * t)
}

/// Intersection area using caller-provided scratch buffers (each of at least
/// `subject.len() + clip.len()` points). `clip` must be positively oriented.
fn clip_area(subject: &[Point], clip: &[Point], buf_a: &mut [Point], buf_b: &mut [Point]) -> f64 {
    let n = subject.len();
    buf_a[..n].copy_from_slice(subject);
    let (mut src, mut dst) = (buf_a, buf_b);
    let mut len = n;
    let m = clip.len();
    for j in 0..m {
        if len == 0 {
            return 0.0;
        }
        let (a, b) = (clip[j], clip[(j + 1) % m]);
        len = clip_half_plane(&src[..len], a, b, dst);
        std::mem::swap(&mut src, &mut dst);
    }
    if len < 3 {
        0.0
    } else {
        polygon_area(&src[..len])
    }
}

/// Exact area of the intersection of two **convex** polygons given by their vertices in
/// either order (square pixels). Degenerate polygons (fewer than 3 vertices, zero area) and
/// non-finite coordinates give 0.
pub fn convex_intersection_area(a: &[Point], b: &[Point]) -> f64 {
    if a.len() < 3 || b.len() < 3 || !a.iter().chain(b).all(Point::is_finite) {
        return 0.0;
    }
    let need = a.len() + b.len() + 1;
    let sa = signed_area(a);
    let sb = signed_area(b);
    if sa == 0.0 || sb == 0.0 {
        return 0.0;
    }
    // Orient the clip polygon positively; the subject's orientation does not matter.
    const SMALL: usize = 24;
    let mut clip_small = [Point::default(); SMALL];
    let mut clip_vec = Vec::new();
    let clip: &mut [Point] = if b.len() <= SMALL {
        &mut clip_small[..b.len()]
    } else {
        clip_vec.resize(b.len(), Point::default());
        &mut clip_vec
    };
    clip.copy_from_slice(b);
    if sb < 0.0 {
        clip.reverse();
    }
    if need <= SMALL {
        let mut ba = [Point::default(); SMALL];
        let mut bb = [Point::default(); SMALL];
        clip_area(a, clip, &mut ba, &mut bb)
    } else {
        let mut ba = vec![Point::default(); need];
        let mut bb = vec![Point::default(); need];
        clip_area(a, clip, &mut ba, &mut bb)
    }
}

fn iou_from(inter: f64, area_a: f64, area_b: f64) -> f64 {
    let union = area_a + area_b - inter;
    if union > 0.0 && inter.is_finite() {
        (inter / union).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// IoU (Jaccard index) of two convex quadrilaterals given as corners in any cyclic order
/// and orientation; 0 for degenerate or non-finite input.
pub fn quad_iou(a: &[Point; 4], b: &[Point; 4]) -> f64 {
    let inter = convex_intersection_area(a, b);
    iou_from(inter, polygon_area(a), polygon_area(b))
}

/// Area of the overlap of two grasp rectangles, square pixels (0 if either is degenerate).
pub fn rect_intersection(a: &GraspRect, b: &GraspRect) -> f64 {
    // Quick rejection: centres further apart than the sum of the circumradii.
    let ra = a.width.hypot(a.height) / 2.0;
    let rb = b.width.hypot(b.height) / 2.0;
    let (dx, dy) = (a.cx - b.cx, a.cy - b.cy);
    let reach = ra + rb;
    if dx * dx + dy * dy >= reach * reach {
        return 0.0;
    }
    convex_intersection_area(&a.corners(), &b.corners())
}

/// Exact IoU of two oriented grasp rectangles, in `[0, 1]`. Degenerate (zero-area) or
/// non-finite rectangles give 0; use [`try_rect_iou`] to tell those apart.
pub fn rect_iou(a: &GraspRect, b: &GraspRect) -> f64 {
    let (aa, ab) = (a.area(), b.area());
    if !(aa > 0.0 && ab > 0.0) {
        return 0.0;
    }
    iou_from(rect_intersection(a, b), aa, ab)
}

/// Like [`rect_iou`] but errors on a degenerate or non-finite rectangle.
pub fn try_rect_iou(a: &GraspRect, b: &GraspRect) -> Result<f64, GeometryError> {
    a.validate()?;
    b.validate()?;
    Ok(rect_iou(a, b))
}

/// Area of the overlap of a grasp rectangle with an axis-aligned box, square pixels.
pub fn rect_bbox_intersection(r: &GraspRect, b: &BBox) -> f64 {
    if b.area() <= 0.0 || r.area().is_nan() || r.area() <= 0.0 {
        return 0.0;
    }
    convex_intersection_area(&r.corners(), &b.corners())
}

/// Exact IoU of a grasp rectangle with an axis-aligned box, in `[0, 1]`.
pub fn rect_bbox_iou(r: &GraspRect, b: &BBox) -> f64 {
    iou_from(rect_bbox_intersection(r, b), r.area(), b.area())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_4, PI};

    /// Independent estimate: scan the plane in thin horizontal strips and, in each strip
    /// midline, intersect the x-intervals covered by the two convex polygons exactly.
    /// Error is O(strip height squared) — nothing shared with the clipping code.
    fn scanline_areas(a: &[Point; 4], b: &[Point; 4], rows: usize) -> (f64, f64, f64) {
        let all: Vec<Point> = a.iter().chain(b).copied().collect();
        let ymin = all.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let ymax = all.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let dy = (ymax - ymin) / rows as f64;
        let span = |poly: &[Point; 4], y: f64| -> Option<(f64, f64)> {
            let mut xs = vec![];
            for i in 0..4 {
                let (p, q) = (poly[i], poly[(i + 1) % 4]);
                if (p.y <= y && q.y > y) || (q.y <= y && p.y > y) {
                    xs.push(p.x + (y - p.y) / (q.y - p.y) * (q.x - p.x));
                }
            }
            if xs.len() < 2 {
                return None;
            }
            let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            Some((lo, hi))
        };
        let (mut sa, mut sb, mut si) = (0.0, 0.0, 0.0);
        for r in 0..rows {
            let y = ymin + (r as f64 + 0.5) * dy;
            let ia = span(a, y);
            let ib = span(b, y);
            if let Some((l, h)) = ia {
                sa += (h - l) * dy;
            }
            if let Some((l, h)) = ib {
                sb += (h - l) * dy;
            }
            if let (Some((la, ha)), Some((lb, hb))) = (ia, ib) {
                si += (ha.min(hb) - la.max(lb)).max(0.0) * dy;
            }
        }
        (sa, sb, si)
    }

    fn rect() -> impl Strategy<Value = GraspRect> {
        (
            -40.0f64..40.0,
            -40.0f64..40.0,
            1.0f64..60.0,
            1.0f64..60.0,
            -PI..PI,
        )
            .prop_map(|(x, y, w, h, a)| GraspRect::new(x, y, w, h, a))
    }

    #[test]
    fn known_overlaps() {
        let a = GraspRect::new(0.0, 0.0, 2.0, 2.0, 0.0);
        let b = GraspRect::new(1.0, 0.0, 2.0, 2.0, 0.0);
        assert!((rect_iou(&a, &b) - 2.0 / 6.0).abs() < 1e-12);
        // a square and itself turned 45 degrees: octagon of area 8(sqrt2 - 1) for side 2
        let c = GraspRect::new(0.0, 0.0, 2.0, 2.0, FRAC_PI_4);
        let inter = 8.0 * (2f64.sqrt() - 1.0);
        assert!((rect_iou(&a, &c) - inter / (8.0 - inter)).abs() < 1e-12);
        assert_eq!(
            rect_iou(&a, &GraspRect::new(100.0, 0.0, 2.0, 2.0, 0.0)),
            0.0
        );
        let bx = BBox::new(-1.0, -1.0, 1.0, 1.0);
        assert!((rect_bbox_iou(&a, &bx) - 1.0).abs() < 1e-12);
        assert!((rect_bbox_intersection(&b, &bx) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn degenerate_and_nan_give_zero_or_error() {
        let a = GraspRect::new(0.0, 0.0, 2.0, 2.0, 0.0);
        for bad in [
            GraspRect::new(0.0, 0.0, 0.0, 2.0, 0.0),
            GraspRect::new(f64::NAN, 0.0, 2.0, 2.0, 0.0),
            GraspRect::new(0.0, 0.0, 2.0, 2.0, f64::NAN),
            GraspRect::new(0.0, 0.0, f64::INFINITY, 2.0, 0.0),
        ] {
            assert_eq!(rect_iou(&a, &bad), 0.0);
            assert_eq!(rect_iou(&bad, &a), 0.0);
            assert!(try_rect_iou(&a, &bad).is_err());
            assert_eq!(rect_bbox_iou(&bad, &BBox::new(0.0, 0.0, 1.0, 1.0)), 0.0);
        }
        let line = [
            Point::new(0.0, 0.0),
            Point::new(1.0, 1.0),
            Point::new(2.0, 2.0),
        ];
        assert_eq!(convex_intersection_area(&line, &a.corners()), 0.0);
        assert_eq!(convex_intersection_area(&[], &a.corners()), 0.0);
    }

    #[test]
    fn many_vertices_use_the_heap_path() {
        let circle = |r: f64, n: usize| -> Vec<Point> {
            (0..n)
                .map(|i| {
                    let t = 2.0 * PI * i as f64 / n as f64;
                    Point::new(r * t.cos(), r * t.sin())
                })
                .collect()
        };
        let a = circle(1.0, 40);
        let b = circle(1.0, 40);
        assert!((convex_intersection_area(&a, &b) - polygon_area(&a)).abs() < 1e-9);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn iou_in_unit_interval_and_symmetric(a in rect(), b in rect()) {
            let i = rect_iou(&a, &b);
            prop_assert!((0.0..=1.0).contains(&i));
            prop_assert!((i - rect_iou(&b, &a)).abs() < 1e-9);
        }

        #[test]
        fn iou_of_identical_is_one(a in rect()) {
            prop_assert!((rect_iou(&a, &a) - 1.0).abs() < 1e-9);
        }

        #[test]
        fn iou_unchanged_by_half_turn_and_corner_order(a in rect(), b in rect(), shift in 0usize..4, rev: bool) {
            let i = rect_iou(&a, &b);
            let b_flipped = GraspRect { angle: b.angle + PI, ..b };
            prop_assert!((i - rect_iou(&a, &b_flipped)).abs() < 1e-9);
            let mut c = b.corners();
            c.rotate_left(shift);
            if rev { c.reverse(); }
            prop_assert!((i - quad_iou(&a.corners(), &c)).abs() < 1e-9);
            // rebuilding from the reordered corners gives the same rectangle geometrically
            let rebuilt = GraspRect::from_corners(&c).unwrap();
            prop_assert!((i - rect_iou(&a, &rebuilt)).abs() < 1e-9);
        }

        #[test]
        fn agrees_with_scanline_raster(a in rect(), b in rect()) {
            let (ca, cb) = (a.corners(), b.corners());
            let (sa, sb, si) = scanline_areas(&ca, &cb, 4000);
            let raster = si / (sa + sb - si);
            prop_assert!((rect_iou(&a, &b) - raster).abs() < 1e-3,
                "exact {} raster {}", rect_iou(&a, &b), raster);
        }

        #[test]
        fn rect_box_iou_matches_rect_iou_of_the_box(a in rect(), b in rect()) {
            let bx = BBox::from_centre(b.cx, b.cy, b.width, b.height);
            let as_rect = GraspRect::new(b.cx, b.cy, b.width, b.height, 0.0);
            prop_assert!((rect_bbox_iou(&a, &bx) - rect_iou(&a, &as_rect)).abs() < 1e-9);
        }
    }
}
