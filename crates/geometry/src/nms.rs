//! Greedy non-maximum suppression over boxes and oriented rectangles.

use crate::{BBox, GraspRect, rect_iou};
use std::borrow::Borrow;

/// Indices in order of descending score (NaN scores last, ties by index: deterministic).
fn order_by_score(scores: &[f32]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    let key = |s: f32| if s.is_nan() { f32::NEG_INFINITY } else { s };
    idx.sort_by(|&a, &b| key(scores[b]).total_cmp(&key(scores[a])).then(a.cmp(&b)));
    idx
}

/// Generic greedy NMS: walks items best score first and keeps one unless its `overlap` with
/// an already kept item is **greater than** `threshold`. Returns the kept indices, best
/// first. `overlap(i, j)` is called only on indices below `scores.len()`.
pub fn nms_by(scores: &[f32], threshold: f64, overlap: impl Fn(usize, usize) -> f64) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for i in order_by_score(scores) {
        if kept.iter().all(|&k| overlap(k, i) <= threshold) {
            kept.push(i);
        }
    }
    kept
}

/// NMS over axis-aligned boxes with the continuous IoU ([`BBox::iou`]). Boxes and scores
/// must have the same length (extra entries of the longer slice are ignored).
pub fn nms_boxes(boxes: &[BBox], scores: &[f32], threshold: f64) -> Vec<usize> {
    let n = boxes.len().min(scores.len());
    nms_by(&scores[..n], threshold, |a, b| boxes[a].iou(&boxes[b]))
}

/// Greedy NMS over oriented grasp rectangles ([`nms_by`] with the exact polygon IoU,
/// [`rect_iou`]: a rectangle is suppressed when its IoU with a kept, better one is above
/// `threshold`), with cheap upper bounds on the IoU tried first (enclosing boxes, areas,
/// crossing strips) so that only pairs that might pass pay for the exact polygon
/// clipping; the result is the plain greedy one's (a property test checks it). Rectangles
/// and scores must have the same length (extra entries of the longer slice are ignored).
/// Returns the kept indices, best first.
pub fn nms_rects<R: Borrow<GraspRect>>(rects: &[R], scores: &[f32], threshold: f64) -> Vec<usize> {
    /// What the bounds need of a rectangle, computed once.
    struct Prepared<'r> {
        rect: &'r GraspRect,
        /// Half extents of the enclosing axis-aligned box.
        half_x: f64,
        half_y: f64,
        area: f64,
        sin: f64,
        cos: f64,
    }
    fn prepare(rect: &GraspRect) -> Prepared<'_> {
        let (sin, cos) = rect.angle.sin_cos();
        let (hw, hh) = (rect.width / 2.0, rect.height / 2.0);
        Prepared {
            rect,
            half_x: cos.abs() * hw + sin.abs() * hh,
            half_y: sin.abs() * hw + cos.abs() * hh,
            area: rect.area(),
            sin,
            cos,
        }
    }
    let n = rects.len().min(scores.len());
    let mut kept: Vec<Prepared> = Vec::new();
    let mut out = Vec::new();
    for i in order_by_score(&scores[..n]) {
        let p = prepare(rects[i].borrow());
        let suppressed = kept.iter().any(|k| {
            // The overlap is at most the enclosing boxes' overlap and the smaller area,
            // so IoU <= ub / (A + B - ub). (Inputs are validated finite.)
            let w = (p.half_x + k.half_x) - (p.rect.cx - k.rect.cx).abs();
            let h = (p.half_y + k.half_y) - (p.rect.cy - k.rect.cy).abs();
            if w <= 0.0 || h <= 0.0 {
                return false;
            }
            let w = w.min(2.0 * p.half_x).min(2.0 * k.half_x);
            let h = h.min(2.0 * p.half_y).min(2.0 * k.half_y);
            let ub = (w * h).min(p.area).min(k.area);
            if ub <= threshold * (p.area + k.area - ub) {
                return false;
            }
            // sin and cos of the angle between them, from the cached values.
            let sin = p.sin * k.cos - p.cos * k.sin;
            let cos = p.cos * k.cos + p.sin * k.sin;
            let ub = ub.min(strip_bound(p.rect, k.rect, sin, cos));
            if ub <= threshold * (p.area + k.area - ub) {
                return false;
            }
            rect_iou(p.rect, k.rect) > threshold
        });
        if !suppressed {
            kept.push(p);
            out.push(i);
        }
    }
    out
}

/// An upper bound on the overlap area of two rectangles from their orientations alone
/// (`sin`, `cos` of the angle between them): each rectangle lies in two strips (widths
/// `width` and `height`), and two strips of widths `p`, `q` crossing at angle `d` meet in
/// a parallelogram of area `p q / |sin d|`. Infinite for parallel strips.
fn strip_bound(a: &GraspRect, b: &GraspRect, sin: f64, cos: f64) -> f64 {
    let (sin, cos) = (sin.abs(), cos.abs());
    // Strips across a's opening (width a.height) and b's (width b.height) cross at d;
    // a strip along one and across the other cross at d + pi/2.
    let same = (a.height * b.height).min(a.width * b.width);
    let cross = (a.height * b.width).min(a.width * b.height);
    let by_sin = if sin > 1e-12 {
        same / sin
    } else {
        f64::INFINITY
    };
    let by_cos = if cos > 1e-12 {
        cross / cos
    } else {
        f64::INFINITY
    };
    by_sin.min(by_cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain greedy rotated NMS, the oracle of [`nms_rects`]'s bounds.
    fn naive_nms_rects(rects: &[GraspRect], scores: &[f32], threshold: f64) -> Vec<usize> {
        nms_by(scores, threshold, |a, b| rect_iou(&rects[a], &rects[b]))
    }

    #[test]
    fn suppresses_overlaps_keeps_order() {
        let boxes = [
            BBox::new(0.0, 0.0, 10.0, 10.0),
            BBox::new(1.0, 0.0, 11.0, 10.0),
            BBox::new(50.0, 50.0, 60.0, 60.0),
        ];
        let kept = nms_boxes(&boxes, &[0.5, 0.9, 0.7], 0.3);
        assert_eq!(kept, vec![1, 2]);
        let kept = nms_boxes(&boxes, &[0.5, 0.9, f32::NAN], 0.99);
        assert_eq!(kept, vec![1, 0, 2]);
        assert!(nms_boxes(&[], &[], 0.5).is_empty());
    }

    #[test]
    fn rotated_nms_sees_orientation() {
        let a = GraspRect::new(0.0, 0.0, 40.0, 10.0, 0.0);
        let b = GraspRect::new(0.0, 0.0, 40.0, 10.0, std::f64::consts::FRAC_PI_2);
        let c = GraspRect::new(1.0, 0.0, 40.0, 10.0, 0.0);
        assert_eq!(nms_rects(&[a, b, c], &[0.9, 0.8, 0.7], 0.3), vec![0, 1]);
    }

    proptest::proptest! {
        /// The cheap bounds never change the result: the same as the plain greedy
        /// rotated NMS, for dense piles of rectangles at any angle.
        #[test]
        fn rotated_nms_matches_plain_nms(
            rects in proptest::collection::vec(
                (0.0f64..60.0, 0.0f64..60.0, 2.0f64..50.0, 2.0f64..50.0, -4.0f64..4.0,
                 0.0f32..1.0),
                0..40),
            threshold in 0.0f64..1.0,
        ) {
            let rs: Vec<GraspRect> = rects
                .iter()
                .map(|&(x, y, w, h, a, _)| GraspRect::new(x, y, w, h, a))
                .collect();
            let scores: Vec<f32> = rects.iter().map(|r| r.5).collect();
            let refs: Vec<&GraspRect> = rs.iter().collect();
            proptest::prop_assert_eq!(
                nms_rects(&refs, &scores, threshold),
                naive_nms_rects(&rs, &scores, threshold)
            );
        }
    }
}
