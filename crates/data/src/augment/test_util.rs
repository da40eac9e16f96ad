//! Test scenes and checks shared by the tests of the augmentation steps.

use super::Labelled;
use crate::image_io::{DepthImage, RgbImage};
use crate::{GraspAnn, ObjectAnn};
use image::Rgb;
use mtgrasp_geometry::{BBox, GraspRect, Point, angle_diff_mod_pi};
use proptest::prelude::*;

/// A box at fractions of the image, on whole pixels (so that transforms are exact).
fn frac_box(w: u32, h: u32, f: [f64; 4]) -> BBox {
    let (w, h) = (f64::from(w) - 1.0, f64::from(h) - 1.0);
    BBox::new(
        (f[0] * w).round(),
        (f[1] * h).round(),
        (f[2] * w).round(),
        (f[3] * h).round(),
    )
}

pub(super) fn scene(w: u32, h: u32, rects: &[GraspRect]) -> Labelled {
    let rgb = RgbImage::from_fn(w, h, |x, y| {
        Rgb([
            (x * 7 % 256) as u8,
            (y * 5 % 256) as u8,
            ((x + y) % 256) as u8,
        ])
    });
    let depth = DepthImage::from_vec(
        w,
        h,
        (0..w * h).map(|i| 0.5 + (i % 97) as f32 * 0.01).collect(),
    )
    .unwrap();
    let objects = vec![
        ObjectAnn {
            index: 1,
            class: 3,
            bbox: frac_box(w, h, [0.1, 0.1, 0.5, 0.5]),
            difficult: false,
            parents: vec![2],
            children: vec![],
        },
        ObjectAnn {
            index: 2,
            class: 0,
            bbox: frac_box(w, h, [0.3, 0.25, 0.9, 0.9]),
            difficult: false,
            parents: vec![],
            children: vec![1],
        },
    ];
    let grasps = rects
        .iter()
        .enumerate()
        .map(|(i, r)| GraspAnn {
            corners: r.corners(),
            object: Some(1 + (i % 2) as u32),
            positive: true,
        })
        .collect();
    Labelled {
        rgb,
        depth: Some(depth),
        objects,
        grasps,
    }
}

pub(super) fn rect_strategy(w: f64, h: f64) -> impl Strategy<Value = GraspRect> {
    (
        1.0..w - 2.0,
        1.0..h - 2.0,
        2.0f64..30.0,
        1.0f64..15.0,
        -4.0f64..4.0,
    )
        .prop_map(|(cx, cy, gw, gh, a)| GraspRect::new(cx, cy, gw, gh, a))
}

pub(super) fn assert_rect_moved(
    before: &GraspAnn,
    after: &GraspAnn,
    centre: Point,
    dangle: f64,
    mirror: bool,
) {
    let b = before.rect().unwrap();
    let a = after.rect().unwrap();
    assert!(
        (a.cx - centre.x).abs() < 1e-9 && (a.cy - centre.y).abs() < 1e-9,
        "{a:?} vs {centre:?}"
    );
    assert!((a.width - b.width).abs() < 1e-9 && (a.height - b.height).abs() < 1e-9);
    let want = if mirror {
        dangle - b.angle
    } else {
        b.angle + dangle
    };
    assert!(
        angle_diff_mod_pi(a.angle, want) < 1e-9,
        "angle {} want {}",
        a.angle,
        want
    );
}

pub(super) fn boxes_inside(l: &Labelled) -> bool {
    let (w, h) = (f64::from(l.width()) - 1.0, f64::from(l.height()) - 1.0);
    l.objects.iter().all(|o| {
        o.bbox.xmin >= 0.0
            && o.bbox.ymin >= 0.0
            && o.bbox.xmax <= w + 1e-9
            && o.bbox.ymax <= h + 1e-9
            && o.bbox.xmin <= o.bbox.xmax
            && o.bbox.ymin <= o.bbox.ymax
    })
}
