//! The channel layout of each head's output, in one place: what value of an anchor sits in
//! which channel. [`crate::net`] sizes the output convolutions and places the prior bias
//! with it, [`crate::loss`] slices its terms with it and [`crate::decode`] reads
//! detections with it.
//!
//! An output tensor of a head at one scale is `[batch, anchors * values, h, w]`,
//! anchor-major: anchor `a`'s values are channels `a * values .. (a + 1) * values`, in the
//! order of [`AnchorLayout`]:
//! - OD + reasoning (C classes): `t_x, t_y, t_w, t_h, t_pr, C class logits, C + 1 FC
//!   logits, C + 1 CC logits` (the last FC / CC entry is "none"): `7 + 3C` values, 100
//!   for VMRD's 31 classes;
//! - GD: `t_x, t_y, t_w, t_h, t_theta, t_pr (graspability), C class logits` (no classes
//!   in GD-only mode): `6 + C` values, 37 for VMRD, 6 for Cornell.

use std::ops::Range;

/// Where each value of one anchor sits among its `values` channels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnchorLayout {
    /// Values per anchor.
    pub values: usize,
    /// The box offsets `t_x, t_y, t_w, t_h`: always channels `0..4`.
    pub boxes: Range<usize>,
    /// The angle offset `t_theta` (GD only).
    pub theta: Option<usize>,
    /// The score logit: objectness (OD) or graspability (GD).
    pub score: usize,
    /// The class logits (empty in GD-only mode).
    pub class: Range<usize>,
    /// The father-class (FC) logits, `C + 1` with "none" last (OD only).
    pub fc: Option<Range<usize>>,
    /// The children-class (CC) logits, `C + 1` with "none" last (OD only).
    pub cc: Option<Range<usize>>,
}

/// The box offsets of every layout.
const BOXES: Range<usize> = 0..4;

impl AnchorLayout {
    /// The OD + reasoning layout for `classes` object classes.
    pub fn od(classes: usize) -> Self {
        let class = 5..5 + classes;
        let fc = class.end..class.end + classes + 1;
        let cc = fc.end..fc.end + classes + 1;
        Self {
            values: cc.end,
            boxes: BOXES,
            theta: None,
            score: 4,
            class,
            fc: Some(fc),
            cc: Some(cc),
        }
    }

    /// The GD layout with `classes` grasp classes (0 in GD-only mode).
    pub fn gd(classes: usize) -> Self {
        Self {
            values: 6 + classes,
            boxes: BOXES,
            theta: Some(4),
            score: 5,
            class: 6..6 + classes,
            fc: None,
            cc: None,
        }
    }

    /// The `t_x, t_y` channels.
    pub fn centre(&self) -> Range<usize> {
        self.boxes.start..self.boxes.start + 2
    }

    /// The `t_w, t_h` channels.
    pub fn size(&self) -> Range<usize> {
        self.boxes.start + 2..self.boxes.end
    }

    /// Number of class logits.
    pub fn classes(&self) -> usize {
        self.class.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vmrd_sizes_and_order() {
        let od = AnchorLayout::od(31);
        assert_eq!(od.values, 100);
        assert_eq!((od.score, od.class.clone()), (4, 5..36));
        assert_eq!(od.fc, Some(36..68));
        assert_eq!(od.cc, Some(68..100));
        let gd = AnchorLayout::gd(31);
        assert_eq!(gd.values, 37);
        assert_eq!((gd.theta, gd.score, gd.class.clone()), (Some(4), 5, 6..37));
        let cornell = AnchorLayout::gd(0);
        assert_eq!(cornell.values, 6);
        assert!(cornell.class.is_empty());
        assert_eq!((od.centre(), od.size()), (0..2, 2..4));
    }

    #[test]
    fn ranges_tile_the_values_without_gaps() {
        for c in [0, 1, 8, 31] {
            for l in [AnchorLayout::od(c), AnchorLayout::gd(c)] {
                let mut covered = vec![0u8; l.values];
                let mut mark = |r: Range<usize>| r.for_each(|i| covered[i] += 1);
                mark(l.boxes.clone());
                mark(l.score..l.score + 1);
                if let Some(t) = l.theta {
                    mark(t..t + 1);
                }
                mark(l.class.clone());
                l.fc.clone().into_iter().for_each(&mut mark);
                l.cc.clone().into_iter().for_each(&mut mark);
                assert!(covered.iter().all(|&n| n == 1), "{l:?}: {covered:?}");
            }
        }
    }
}
