//! What happens to labels when an image is transformed (see the module doc of [`super`]).

use crate::{GraspAnn, ObjectAnn};
use mtgrasp_geometry::{BBox, Point};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// What happens to labels near the border of a transformed image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelRules {
    /// Smallest share (0..=1) of a transformed box's area that must stay inside the output
    /// for the object to be kept.
    pub min_box_visible: f64,
    /// Colour of crop pixels that lie outside the source image.
    pub fill_rgb: [u8; 3],
}

impl Default for LabelRules {
    fn default() -> Self {
        Self {
            min_box_visible: 0.5,
            fill_rgb: [128, 128, 128],
        }
    }
}

/// VOC "+1" area of a box in pixel indices; 0 for empty or NaN boxes.
fn voc_area(b: &BBox) -> f64 {
    if !b.is_finite() {
        return 0.0;
    }
    (b.xmax - b.xmin + 1.0).max(0.0) * (b.ymax - b.ymin + 1.0).max(0.0)
}

/// Moves the labels through `map` into a `w x h` output, applying the rules of the module
/// doc.
pub(super) fn map_labels(
    objects: &[ObjectAnn],
    grasps: &[GraspAnn],
    map: impl Fn(Point) -> Point,
    w: u32,
    h: u32,
    rules: &LabelRules,
) -> (Vec<ObjectAnn>, Vec<GraspAnn>) {
    let (xmax, ymax) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
    let mut kept_objects = Vec::with_capacity(objects.len());
    let mut dropped: BTreeSet<u32> = BTreeSet::new();
    for o in objects {
        let moved = BBox::enclosing(&o.bbox.corners().map(&map));
        let clipped = BBox::new(
            moved.xmin.max(0.0),
            moved.ymin.max(0.0),
            moved.xmax.min(xmax),
            moved.ymax.min(ymax),
        );
        let full = voc_area(&moved);
        let visible = clipped.xmin <= clipped.xmax
            && clipped.ymin <= clipped.ymax
            && full > 0.0
            && voc_area(&clipped) >= rules.min_box_visible * full - 1e-9;
        if visible {
            kept_objects.push(ObjectAnn {
                bbox: clipped,
                ..o.clone()
            });
        } else {
            dropped.insert(o.index);
        }
    }
    if !dropped.is_empty() {
        for o in &mut kept_objects {
            o.parents.retain(|p| !dropped.contains(p));
            o.children.retain(|c| !dropped.contains(c));
        }
    }
    let kept_grasps = grasps
        .iter()
        .filter(|g| g.object.is_none_or(|i| !dropped.contains(&i)))
        .filter_map(|g| {
            let corners = g.corners.map(&map);
            let cx = (corners[0].x + corners[2].x) / 2.0;
            let cy = (corners[0].y + corners[2].y) / 2.0;
            ((0.0..=xmax).contains(&cx) && (0.0..=ymax).contains(&cy)).then(|| GraspAnn {
                corners,
                ..g.clone()
            })
        })
        .collect();
    (kept_objects, kept_grasps)
}

#[cfg(test)]
mod tests {
    use super::super::test_util::scene;
    use super::super::{CropWindow, crop};
    use super::*;
    use mtgrasp_geometry::GraspRect;

    #[test]
    fn dropped_objects_take_their_grasps_and_relations() {
        let l = scene(
            40,
            40,
            &[
                GraspRect::new(8.0, 8.0, 4.0, 2.0, 0.0),
                GraspRect::new(30.0, 30.0, 4.0, 2.0, 0.0),
            ],
        );
        // object 1 spans (4,4)-(20,20); the window keeps only its bottom-right corner
        let win = CropWindow {
            x0: 17,
            y0: 17,
            width: 23,
            height: 23,
        };
        let c = crop(&l, win, &LabelRules::default());
        assert_eq!(c.objects.len(), 1);
        assert_eq!(c.objects[0].index, 2);
        assert!(
            c.objects[0].children.is_empty(),
            "relation to the dropped object removed"
        );
        assert!(c.grasps.iter().all(|g| g.object == Some(2)));
        let keep_all = LabelRules {
            min_box_visible: 0.0,
            ..LabelRules::default()
        };
        let c = crop(&l, win, &keep_all);
        assert_eq!(c.objects.len(), 2);
        assert_eq!(c.objects[0].bbox, BBox::new(0.0, 0.0, 3.0, 3.0));
    }
}
