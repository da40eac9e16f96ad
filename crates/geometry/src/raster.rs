//! Pixel-raster IoU as the GR-ConvNet / GG-CNN evaluation computes it.
//!
//! That evaluation (`utils/dataset_processing/grasp.py`, `GraspRectangle.iou`) fills both
//! quadrilaterals with `skimage.draw.polygon` and divides the pixels covered twice by the
//! pixels covered at least once. This module counts the same pixel sets:
//!
//! - a pixel is the integer point `(column, row)`; the polygon's vertices are used as given
//!   (any quadrilateral, in their order, not a rebuilt rectangle);
//! - rows `trunc(max(0, min row)) ..= ceil(max row)` and columns likewise are tested, so
//!   nothing left of column 0 or above row 0 is ever counted (`skimage` never draws
//!   negative indices);
//! - a pixel counts when scikit-image's `point_in_polygon` (O'Rourke's crossing test,
//!   scikit-image 0.18 and later) calls it inside, on an edge, or within `1e-12` of a
//!   vertex, with that test's floating-point expressions evaluated in the same order.
//!
//! Counting is by scan line: on one row, each edge's crossing test is monotone in the
//! column, so a binary search finds where it changes, and a row costs a few dozen test
//! evaluations however wide the polygon is. The cost is bounded by the canvas
//! ([`RasterCanvas`]): only rows and columns inside it are counted.

use crate::{GraspRect, Point};

/// The pixels a raster counts: columns `0..cols`, rows `0..rows`.
///
/// The peers' canvas is clipped only at row and column 0 (`skimage.draw.polygon` is called
/// without `shape`, and the canvas grows to the largest pixel drawn), so a canvas that
/// holds both polygons gives their number exactly. [`RasterCanvas::default`] is 65,536
/// pixels each way: far beyond any image, while a polygon reaching past it would need a
/// canvas of gigabytes there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RasterCanvas {
    /// Number of columns (pixels `0..cols` count).
    pub cols: u32,
    /// Number of rows (pixels `0..rows` count).
    pub rows: u32,
}

impl RasterCanvas {
    /// A canvas of `cols` x `rows` pixels.
    pub const fn new(cols: u32, rows: u32) -> Self {
        Self { cols, rows }
    }
}

impl Default for RasterCanvas {
    fn default() -> Self {
        Self::new(1 << 16, 1 << 16)
    }
}

/// `point_in_polygon`'s vertex tolerance.
const VERTEX_EPS: f64 = 1e-12;

/// Coordinates at or beyond this magnitude (or non-finite) make a polygon empty: the
/// peers' code cannot index such pixels, and the crossing arithmetic would lose exactness.
const MAX_COORD: f64 = (1u64 << 53) as f64;

#[cfg(test)]
/// scikit-image's `point_in_polygon` for the pixel `(x, y)` = (column, row): true for
/// inside, on an edge or at a vertex. `xs`: vertex columns, `ys`: vertex rows.
fn pixel_test(xs: &[f64], ys: &[f64], x: f64, y: f64) -> bool {
    let n = xs.len();
    let (mut x1, mut y1) = (xs[n - 1] - x, ys[n - 1] - y);
    let (mut right, mut left) = (0u32, 0u32);
    for i in 0..n {
        let (x0, y0) = (xs[i] - x, ys[i] - y);
        if -VERTEX_EPS < x0 && x0 < VERTEX_EPS && -VERTEX_EPS < y0 && y0 < VERTEX_EPS {
            return true;
        }
        if (y0 > 0.0) != (y1 > 0.0) && (x0 * y1 - x1 * y0) / (y1 - y0) > 0.0 {
            right += 1;
        }
        if (y0 < 0.0) != (y1 < 0.0) && (x0 * y1 - x1 * y0) / (y1 - y0) < 0.0 {
            left += 1;
        }
        x1 = x0;
        y1 = y0;
    }
    // EDGE when the parities differ, INSIDE when `right` is odd: either is odd
    right % 2 == 1 || left % 2 == 1
}

/// The integers of `lo..=hi` (`lo <= hi`) where `p` holds, `p` being monotone there: one
/// half-open interval `[a, b)`, possibly empty.
fn monotone_run(lo: i64, hi: i64, p: impl Fn(i64) -> bool) -> (i64, i64) {
    match (p(lo), p(hi)) {
        (true, true) => (lo, hi + 1),
        (false, false) => (lo, lo),
        (true, false) => {
            let (mut t, mut f) = (lo, hi);
            while f - t > 1 {
                let m = t + (f - t) / 2;
                if p(m) { t = m } else { f = m }
            }
            (lo, t + 1)
        }
        (false, true) => {
            let (mut f, mut t) = (lo, hi);
            while t - f > 1 {
                let m = f + (t - f) / 2;
                if p(m) { t = m } else { f = m }
            }
            (t, hi + 1)
        }
    }
}

/// A polygon ready for scanning: vertex columns and rows, and its pixel range (inclusive)
/// after clipping to the canvas; `None` when nothing can be drawn.
struct Scan {
    xs: Vec<f64>,
    ys: Vec<f64>,
    rows: (i64, i64),
    cols: (i64, i64),
}

impl Scan {
    fn new(poly: &[Point], canvas: RasterCanvas) -> Option<Self> {
        if poly.is_empty()
            || !poly
                .iter()
                .all(|p| p.x.abs() < MAX_COORD && p.y.abs() < MAX_COORD)
        {
            return None;
        }
        let xs: Vec<f64> = poly.iter().map(|p| p.x).collect();
        let ys: Vec<f64> = poly.iter().map(|p| p.y).collect();
        let range = |v: &[f64], size: u32| {
            let min = v.iter().copied().fold(f64::INFINITY, f64::min);
            let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            // skimage: int(max(0, min)) ..= int(ceil(max)), then our canvas
            let lo = min.max(0.0).trunc() as i64;
            let hi = (max.ceil() as i64).min(i64::from(size) - 1);
            (lo <= hi).then_some((lo, hi))
        };
        let rows = range(&ys, canvas.rows)?;
        let cols = range(&xs, canvas.cols)?;
        Some(Self { xs, ys, rows, cols })
    }

    /// The pixels of row `r` in the polygon, as sorted disjoint half-open column runs.
    fn row(&self, r: i64, out: &mut Vec<(i64, i64)>) {
        out.clear();
        if r < self.rows.0 || r > self.rows.1 {
            return;
        }
        let (lo, hi) = self.cols;
        let y = r as f64;
        let (xs, ys) = (&self.xs, &self.ys);
        let n = xs.len();
        // runs toggling the right / left crossing parity, and pixels forced by a vertex
        let mut right: Vec<(i64, i64)> = Vec::with_capacity(n);
        let mut left: Vec<(i64, i64)> = Vec::with_capacity(n);
        let mut vertex: Vec<(i64, i64)> = Vec::new();
        let mut j = n - 1;
        for i in 0..n {
            let (y0, y1) = (ys[i] - y, ys[j] - y);
            let cross = |c: i64| {
                let x = c as f64;
                let (x0, x1) = (xs[i] - x, xs[j] - x);
                (x0 * y1 - x1 * y0) / (y1 - y0)
            };
            if (y0 > 0.0) != (y1 > 0.0) {
                right.push(monotone_run(lo, hi, |c| cross(c) > 0.0));
            }
            if (y0 < 0.0) != (y1 < 0.0) {
                left.push(monotone_run(lo, hi, |c| cross(c) < 0.0));
            }
            if -VERTEX_EPS < y0 && y0 < VERTEX_EPS {
                for c in [xs[i].floor(), xs[i].ceil()] {
                    let x0 = xs[i] - c;
                    let c = c as i64;
                    if -VERTEX_EPS < x0 && x0 < VERTEX_EPS && (lo..=hi).contains(&c) {
                        vertex.push((c, c + 1));
                    }
                }
            }
            j = i;
        }
        let mut cuts: Vec<i64> = right
            .iter()
            .chain(&left)
            .chain(&vertex)
            .flat_map(|&(a, b)| [a, b])
            .collect();
        cuts.sort_unstable();
        cuts.dedup();
        let odd = |runs: &[(i64, i64)], c: i64| {
            runs.iter().filter(|&&(a, b)| a <= c && c < b).count() % 2 == 1
        };
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let inside = odd(&right, a) || odd(&left, a) || vertex.iter().any(|&(v, _)| v == a);
            if inside {
                match out.last_mut() {
                    Some(last) if last.1 == a => last.1 = b,
                    _ => out.push((a, b)),
                }
            }
        }
    }
}

fn run_len(runs: &[(i64, i64)]) -> u64 {
    runs.iter().map(|&(a, b)| (b - a) as u64).sum()
}

fn overlap_len(a: &[(i64, i64)], b: &[(i64, i64)]) -> u64 {
    let (mut i, mut j, mut n) = (0, 0, 0u64);
    while i < a.len() && j < b.len() {
        let (s, e) = (a[i].0.max(b[j].0), a[i].1.min(b[j].1));
        if s < e {
            n += (e - s) as u64;
        }
        if a[i].1 < b[j].1 { i += 1 } else { j += 1 }
    }
    n
}

/// Pixels `skimage.draw.polygon` fills for the polygon `poly` (vertices as given, `x` =
/// column, `y` = row), counting only those on `canvas`. 0 for an empty or non-finite
/// polygon.
pub fn raster_polygon_pixels(poly: &[Point], canvas: RasterCanvas) -> u64 {
    let Some(s) = Scan::new(poly, canvas) else {
        return 0;
    };
    let mut row = Vec::new();
    (s.rows.0..=s.rows.1)
        .map(|r| {
            s.row(r, &mut row);
            run_len(&row)
        })
        .sum()
}

/// Pixel counts `(intersection, union)` of two polygons filled as
/// [`raster_polygon_pixels`] fills them.
pub fn raster_polygon_counts(a: &[Point], b: &[Point], canvas: RasterCanvas) -> (u64, u64) {
    let (sa, sb) = (Scan::new(a, canvas), Scan::new(b, canvas));
    let range = |s: &Option<Scan>| s.as_ref().map(|s| s.rows);
    let (r0, r1) = match (range(&sa), range(&sb)) {
        (None, None) => return (0, 0),
        (Some(r), None) | (None, Some(r)) => r,
        (Some(p), Some(q)) => (p.0.min(q.0), p.1.max(q.1)),
    };
    let (mut ra, mut rb) = (Vec::new(), Vec::new());
    let (mut inter, mut union) = (0u64, 0u64);
    for r in r0..=r1 {
        ra.clear();
        rb.clear();
        if let Some(s) = &sa {
            s.row(r, &mut ra);
        }
        if let Some(s) = &sb {
            s.row(r, &mut rb);
        }
        let both = overlap_len(&ra, &rb);
        inter += both;
        union += run_len(&ra) + run_len(&rb) - both;
    }
    (inter, union)
}

/// IoU of two polygons on the pixel raster, exactly as GR-ConvNet's and GG-CNN's
/// `GraspRectangle.iou` counts it (after its angle test): pixels filled by both /
/// pixels filled by either, 0 when either polygon fills no pixel.
///
/// The vertices are used as given: the peers round ground-truth corners to whole pixels
/// when they load them, which is the caller's business (see `mtgrasp_eval`). Only pixels
/// on `canvas` count; see [`RasterCanvas`].
pub fn raster_polygon_iou(a: &[Point], b: &[Point], canvas: RasterCanvas) -> f64 {
    let (inter, union) = raster_polygon_counts(a, b, canvas);
    if inter == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

/// [`raster_polygon_iou`] of two rectangles' corners ([`GraspRect::corners`]) on the
/// default canvas; 0 unless both are valid. Small rectangles score noticeably differently
/// from the exact [`crate::rect_iou`]; this exists only to reproduce those peers' numbers.
pub fn raster_rect_iou(a: &GraspRect, b: &GraspRect) -> f64 {
    if !(a.is_valid() && b.is_valid()) {
        return 0.0;
    }
    raster_polygon_iou(&a.corners(), &b.corners(), RasterCanvas::default())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rect_iou;
    use proptest::prelude::*;

    type Corners = [(f64, f64); 4];
    /// (name, polygon, pixels)
    type PixelCase = (&'static str, Corners, u64);
    /// (name, a, b, intersection, union)
    type IouCase = (&'static str, [Point; 4], [Point; 4], u64, u64);

    fn quad(c: Corners) -> [Point; 4] {
        c.map(|(x, y)| Point::new(x, y))
    }

    /// The pixel set by testing every pixel of the polygon's range, as skimage does.
    fn brute_pixels(poly: &[Point], canvas: RasterCanvas) -> Vec<(i64, i64)> {
        let Some(s) = Scan::new(poly, canvas) else {
            return vec![];
        };
        let mut out = Vec::new();
        for r in s.rows.0..=s.rows.1 {
            for c in s.cols.0..=s.cols.1 {
                if pixel_test(&s.xs, &s.ys, c as f64, r as f64) {
                    out.push((r, c));
                }
            }
        }
        out
    }

    fn brute_iou(a: &[Point], b: &[Point], canvas: RasterCanvas) -> (u64, u64) {
        let (pa, pb) = (brute_pixels(a, canvas), brute_pixels(b, canvas));
        let inter = pa.iter().filter(|p| pb.contains(p)).count() as u64;
        (inter, pa.len() as u64 + pb.len() as u64 - inter)
    }

    fn pixels(poly: &[Point]) -> u64 {
        raster_polygon_pixels(poly, RasterCanvas::default())
    }

    /// Hand-counted cases: (polygon, pixels filled). Integer corners put pixels exactly on
    /// edges and vertices, where the inclusion rule decides.
    #[test]
    fn hand_counted_pixels() {
        let table: &[PixelCase] = &[
            // 3 x 2 square, integer corners: columns 10..=13, rows 10..=12, boundary in
            (
                "integer square",
                [(10., 10.), (13., 10.), (13., 12.), (10., 12.)],
                12,
            ),
            // the same with corners given clockwise from another start: same pixels
            (
                "reordered",
                [(13., 12.), (13., 10.), (10., 10.), (10., 12.)],
                12,
            ),
            // half-integer corners: no pixel on the boundary; columns 11..=12, rows 11
            (
                "half-integer",
                [(10.5, 10.5), (12.5, 10.5), (12.5, 11.5), (10.5, 11.5)],
                2,
            ),
            // a diamond |x - 5| + |y - 5| <= 2: 1 + 3 + 5 + 3 + 1 (its edges pass through
            // (4, 4), (6, 4), (4, 6), (6, 6) and the four vertices)
            ("diamond", [(5., 3.), (7., 5.), (5., 7.), (3., 5.)], 13),
            // a non-rectangular quadrilateral (a right trapezoid): rows 0..=4, x from 0 to
            // 2 + y / 2 -> 3 + 3 + 4 + 4 + 5 pixels
            ("trapezoid", [(0., 0.), (2., 0.), (4., 4.), (0., 4.)], 19),
            // a zero-area quadrilateral at an integer point: its vertex pixel
            ("point", [(7., 8.), (7., 8.), (7., 8.), (7., 8.)], 1),
            // a zero-height quadrilateral along a row: only its two vertex pixels (an edge
            // along a row never crosses the test's ray)
            ("segment", [(2., 3.), (6., 3.), (6., 3.), (2., 3.)], 2),
            // the same along a column: its crossings cancel, only the vertices count
            ("column", [(3., 2.), (3., 6.), (3., 6.), (3., 2.)], 2),
            // clipped at column and row 0 as skimage does: columns 0..=2 of -2..=2
            ("left of 0", [(-2., 0.), (2., 0.), (2., 1.), (-2., 1.)], 6),
            (
                "outside",
                [(-5., -5.), (-1., -5.), (-1., -1.), (-5., -1.)],
                0,
            ),
            // a thin sliver that contains no pixel centre
            (
                "sliver",
                [(0.2, 0.2), (5.8, 0.2), (5.8, 0.8), (0.2, 0.8)],
                0,
            ),
        ];
        for (name, c, n) in table {
            let q = quad(*c);
            assert_eq!(pixels(&q), *n, "{name}");
            assert_eq!(
                brute_pixels(&q, RasterCanvas::default()).len() as u64,
                *n,
                "{name}"
            );
        }
    }

    /// Hand-counted IoUs: (a, b, intersection, union).
    #[test]
    fn hand_counted_ious() {
        let sq =
            |x0: f64, y0: f64, x1: f64, y1: f64| quad([(x0, y0), (x1, y0), (x1, y1), (x0, y1)]);
        let table: &[IouCase] = &[
            // 4 x 3 pixels and the same shifted by one column: 3 x 3 shared of 5 x 3
            (
                "shift 1",
                sq(10., 10., 13., 12.),
                sq(11., 10., 14., 12.),
                9,
                15,
            ),
            // IoU exactly 0.25: 5 x 1 pixels (x 0..=4) and 5 x 1 at x 3..=7 share 2 of 8
            ("quarter", sq(0., 0., 4., 0.5), sq(3., 0., 7., 0.5), 2, 8),
            // touching along an edge: the shared column counts for both
            ("touching", sq(0., 0., 2., 2.), sq(2., 0., 4., 2.), 3, 15),
            // a diamond inside its bounding square: 13 of 25
            (
                "diamond in square",
                quad([(5., 3.), (7., 5.), (5., 7.), (3., 5.)]),
                sq(3., 3., 7., 7.),
                13,
                25,
            ),
            // disjoint
            ("apart", sq(0., 0., 2., 2.), sq(5., 5., 6., 6.), 0, 13),
            // one empty (outside the canvas at negative rows)
            ("empty", sq(0., 0., 2., 2.), sq(0., -5., 2., -3.), 0, 9),
        ];
        for (name, a, b, i, u) in table {
            let c = RasterCanvas::default();
            assert_eq!(raster_polygon_counts(a, b, c), (*i, *u), "{name}");
            assert_eq!(brute_iou(a, b, c), (*i, *u), "{name}");
            let want = if *i == 0 { 0.0 } else { *i as f64 / *u as f64 };
            assert_eq!(raster_polygon_iou(a, b, c), want, "{name}");
        }
        let (a, b) = (sq(0., 0., 4., 0.5), sq(3., 0., 7., 0.5));
        assert_eq!(raster_polygon_iou(&a, &b, RasterCanvas::default()), 0.25);
    }

    #[test]
    fn canvas_clips_and_bounds_the_cost() {
        let sq = quad([(0., 0.), (9., 0.), (9., 9.), (0., 9.)]);
        assert_eq!(pixels(&sq), 100);
        assert_eq!(raster_polygon_pixels(&sq, RasterCanvas::new(5, 3)), 15);
        assert_eq!(raster_polygon_pixels(&sq, RasterCanvas::new(0, 3)), 0);
        // huge corners: counted on the canvas only, in well under a second
        let huge = quad([(-1e12, -1e12), (1e12, -1e12), (1e12, 1e12), (-1e12, 1e12)]);
        let t = std::time::Instant::now();
        let c = RasterCanvas::default();
        assert_eq!(raster_polygon_counts(&sq, &huge, c), (100, 1 << 32));
        assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
        // beyond 2^53 or not finite: empty
        let far = quad([(0., 0.), (1e300, 0.), (1e300, 9.), (0., 9.)]);
        assert_eq!(pixels(&far), 0);
        let nan = quad([(0., 0.), (f64::NAN, 0.), (9., 9.), (0., 9.)]);
        assert_eq!(pixels(&nan), 0);
        assert_eq!(raster_polygon_iou(&sq, &nan, c), 0.0);
    }

    #[test]
    fn close_to_exact_for_large_rects() {
        let a = GraspRect::new(100.0, 100.0, 60.0, 20.0, 0.3);
        let b = GraspRect::new(110.0, 104.0, 60.0, 20.0, 0.1);
        assert!((raster_rect_iou(&a, &b) - rect_iou(&a, &b)).abs() < 0.03);
        assert_eq!(
            raster_rect_iou(&a, &GraspRect::new(0.0, 0.0, 0.0, 1.0, 0.0)),
            0.0
        );
        assert!((raster_rect_iou(&a, &a) - 1.0).abs() < 1e-12);
    }

    fn corner() -> impl Strategy<Value = (f64, f64)> {
        // whole, half, 1/64 and arbitrary positions, some left of / above 0
        let v = prop_oneof![
            (-3i32..40).prop_map(f64::from),
            (-6i32..80).prop_map(|v| f64::from(v) / 2.0),
            (-200i32..2600).prop_map(|v| f64::from(v) / 64.0),
            -3.0f64..40.0,
        ];
        (v.clone(), v)
    }

    fn polygon() -> impl Strategy<Value = [Point; 4]> {
        [corner(), corner(), corner(), corner()].prop_map(quad)
    }

    fn rect() -> impl Strategy<Value = GraspRect> {
        (
            0.0f64..60.0,
            0.0f64..60.0,
            1.0f64..40.0,
            1.0f64..30.0,
            -4.0f64..4.0,
        )
            .prop_map(|(x, y, w, h, a)| GraspRect::new(x, y, w, h, a))
    }

    proptest! {
        #[test]
        fn scanline_counts_the_pixels_skimage_tests(a in polygon(), b in polygon()) {
            let c = RasterCanvas::new(30, 25);
            prop_assert_eq!(raster_polygon_counts(&a, &b, c), brute_iou(&a, &b, c));
            let d = RasterCanvas::default();
            prop_assert_eq!(raster_polygon_counts(&a, &b, d), brute_iou(&a, &b, d));
        }

        #[test]
        fn iou_symmetric_in_unit_interval(a in polygon(), b in polygon()) {
            let c = RasterCanvas::default();
            let i = raster_polygon_iou(&a, &b, c);
            prop_assert!((0.0..=1.0).contains(&i));
            prop_assert_eq!(i, raster_polygon_iou(&b, &a, c));
            let n = raster_polygon_pixels(&a, c);
            prop_assert_eq!(raster_polygon_iou(&a, &a, c), if n > 0 { 1.0 } else { 0.0 });
        }

        #[test]
        fn rect_iou_symmetric_and_one_with_itself(a in rect(), b in rect()) {
            let i = raster_rect_iou(&a, &b);
            prop_assert!((0.0..=1.0).contains(&i));
            prop_assert_eq!(i, raster_rect_iou(&b, &a));
            if raster_polygon_pixels(&a.corners(), RasterCanvas::default()) > 0 {
                prop_assert_eq!(raster_rect_iou(&a, &a), 1.0);
            }
        }
    }
}
