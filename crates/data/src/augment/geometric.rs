//! Flips, quarter turns and small rotations: pixels and labels move together.

use super::labels::map_labels;
use super::{LabelRules, Labelled};
use crate::image_io::{DepthImage, RgbImage};
use image::Rgb;
use mtgrasp_geometry::Point;

/// Builds an image of size `w x h` whose pixel `(x, y)` is `src` at `from(x, y)`.
fn remap_rgb(src: &RgbImage, w: u32, h: u32, from: impl Fn(u32, u32) -> (u32, u32)) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let (sx, sy) = from(x, y);
        *src.get_pixel(sx, sy)
    })
}

fn remap_depth(
    src: &DepthImage,
    w: u32,
    h: u32,
    from: impl Fn(u32, u32) -> (u32, u32),
) -> DepthImage {
    let mut data = Vec::with_capacity(w as usize * h as usize);
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = from(x, y);
            data.push(src.get(sx, sy).unwrap_or(0.0));
        }
    }
    DepthImage {
        width: w,
        height: h,
        data,
    }
}

/// Moves every pixel of `l` to a new place: the output is `w x h`, its pixel `(x, y)` is
/// the source's at `from(x, y)`, and label points move by `to` (the same map, forwards, on
/// pixel coordinates). Labels follow the default [`LabelRules`].
fn permute_pixels(
    l: &Labelled,
    w: u32,
    h: u32,
    from: impl Fn(u32, u32) -> (u32, u32) + Copy,
    to: impl Fn(Point) -> Point,
) -> Labelled {
    let (objects, grasps) = map_labels(&l.objects, &l.grasps, to, w, h, &LabelRules::default());
    Labelled {
        rgb: remap_rgb(&l.rgb, w, h, from),
        depth: l.depth.as_ref().map(|d| remap_depth(d, w, h, from)),
        objects,
        grasps,
    }
}

/// Mirrors the image left-right: `x -> W - 1 - x`.
pub fn flip_horizontal(l: &Labelled) -> Labelled {
    let (w, h) = (l.width(), l.height());
    let last = f64::from(w) - 1.0;
    permute_pixels(
        l,
        w,
        h,
        |x, y| (w - 1 - x, y),
        |p| Point::new(last - p.x, p.y),
    )
}

/// Mirrors the image top-bottom: `y -> H - 1 - y`.
pub fn flip_vertical(l: &Labelled) -> Labelled {
    let (w, h) = (l.width(), l.height());
    let last = f64::from(h) - 1.0;
    permute_pixels(
        l,
        w,
        h,
        |x, y| (x, h - 1 - y),
        |p| Point::new(p.x, last - p.y),
    )
}

/// Turns the image by `quarter_turns` x 90 degrees clockwise on screen (`(x, y) ->
/// (H - 1 - y, x)` per turn; a `W x H` image becomes `H x W` for odd turns).
pub fn rotate90(l: &Labelled, quarter_turns: u32) -> Labelled {
    let mut out = l.clone();
    for _ in 0..quarter_turns % 4 {
        let (w, h) = (out.width(), out.height());
        let last_row = f64::from(h) - 1.0;
        // output is h wide, w high; output (x', y') comes from source (y', h - 1 - x')
        out = permute_pixels(
            &out,
            h,
            w,
            |x, y| (y, h - 1 - x),
            |p| Point::new(last_row - p.y, p.x),
        );
    }
    out
}

/// Index `i` mirrored into `0..n` (symmetric padding: `..., 1, 0 | 0, 1, ..., n-1 | n-1,
/// ...`).
fn reflect(i: i64, n: u32) -> u32 {
    let n = i64::from(n.max(1));
    let m = i.rem_euclid(2 * n);
    (if m >= n { 2 * n - 1 - m } else { m }) as u32
}

/// Rotates the image by `angle` radians (positive = clockwise on screen) about `centre`
/// (pixels), keeping its size. RGB is resampled bilinearly, depth by nearest neighbour,
/// both mirrored at the border. Labels follow the rules of the module doc.
pub fn rotate_about(l: &Labelled, angle: f64, centre: Point, rules: &LabelRules) -> Labelled {
    let (w, h) = (l.width(), l.height());
    let (s, c) = angle.sin_cos();
    let forward = |p: Point| {
        let (dx, dy) = (p.x - centre.x, p.y - centre.y);
        Point::new(centre.x + c * dx - s * dy, centre.y + s * dx + c * dy)
    };
    // source position of output pixel (x, y): the inverse rotation
    let back = |x: u32, y: u32| {
        let (dx, dy) = (f64::from(x) - centre.x, f64::from(y) - centre.y);
        (centre.x + c * dx + s * dy, centre.y - s * dx + c * dy)
    };
    let rgb = RgbImage::from_fn(w, h, |x, y| {
        let (sx, sy) = back(x, y);
        if !(sx.is_finite() && sy.is_finite()) {
            return Rgb(rules.fill_rgb);
        }
        let (x0, y0) = (sx.floor(), sy.floor());
        let (fx, fy) = (sx - x0, sy - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let px = |dx: i64, dy: i64| l.rgb.get_pixel(reflect(x0 + dx, w), reflect(y0 + dy, h)).0;
        let (a, b, cc, d) = (px(0, 0), px(1, 0), px(0, 1), px(1, 1));
        let mut out = [0u8; 3];
        for k in 0..3 {
            let top = f64::from(a[k]) * (1.0 - fx) + f64::from(b[k]) * fx;
            let bottom = f64::from(cc[k]) * (1.0 - fx) + f64::from(d[k]) * fx;
            out[k] = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
        }
        Rgb(out)
    });
    let depth = l.depth.as_ref().map(|d| {
        remap_depth(d, w, h, |x, y| {
            let (sx, sy) = back(x, y);
            let (sx, sy) = if sx.is_finite() && sy.is_finite() {
                (sx.round() as i64, sy.round() as i64)
            } else {
                (0, 0)
            };
            (reflect(sx, w), reflect(sy, h))
        })
    });
    let (objects, grasps) = map_labels(&l.objects, &l.grasps, forward, w, h, rules);
    Labelled {
        rgb,
        depth,
        objects,
        grasps,
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{assert_rect_moved, boxes_inside, rect_strategy, scene};
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn pixel_moves_match_label_moves() {
        let l = scene(6, 4, &[]);
        let f = flip_horizontal(&l);
        assert_eq!(f.rgb.get_pixel(0, 1), l.rgb.get_pixel(5, 1));
        assert_eq!(
            f.depth.as_ref().unwrap().get(0, 1),
            l.depth.as_ref().unwrap().get(5, 1)
        );
        let v = flip_vertical(&l);
        assert_eq!(v.rgb.get_pixel(2, 0), l.rgb.get_pixel(2, 3));
        let r = rotate90(&l, 1);
        assert_eq!(r.rgb.dimensions(), (4, 6));
        // source (x, y) -> (H - 1 - y, x)
        assert_eq!(r.rgb.get_pixel(3 - 1, 5), l.rgb.get_pixel(5, 1));
        assert_eq!(
            r.depth.as_ref().unwrap().get(2, 5),
            l.depth.as_ref().unwrap().get(5, 1)
        );
        assert_eq!(rotate90(&l, 4), l);
        assert_eq!(rotate90(&rotate90(&l, 3), 1), l);
        // the zero rotation is the identity on pixels
        let z = rotate_about(&l, 0.0, Point::new(2.5, 1.5), &LabelRules::default());
        assert_eq!(z.rgb, l.rgb);
        assert_eq!(z.depth, l.depth);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn flips_move_rectangles_exactly(rects in proptest::collection::vec(rect_strategy(30.0, 20.0), 1..6)) {
            let l = scene(30, 20, &rects);
            let h = flip_horizontal(&l);
            prop_assert_eq!(h.grasps.len(), l.grasps.len());
            for (b, a) in l.grasps.iter().zip(&h.grasps) {
                let r = b.rect().unwrap();
                assert_rect_moved(b, a, Point::new(29.0 - r.cx, r.cy), 0.0, true);
            }
            let v = flip_vertical(&l);
            for (b, a) in l.grasps.iter().zip(&v.grasps) {
                let r = b.rect().unwrap();
                assert_rect_moved(b, a, Point::new(r.cx, 19.0 - r.cy), 0.0, true);
            }
            prop_assert!(boxes_inside(&h) && boxes_inside(&v));
            // twice is the identity
            let hh = flip_horizontal(&h);
            prop_assert_eq!(&hh.rgb, &l.rgb);
            prop_assert_eq!(&hh.depth, &l.depth);
            prop_assert_eq!(&hh.objects, &l.objects);
            for (a, b) in hh.grasps.iter().zip(&l.grasps) {
                for (p, q) in a.corners.iter().zip(&b.corners) {
                    prop_assert!(p.dist(q) < 1e-9);
                }
            }
            let vv = flip_vertical(&v);
            prop_assert_eq!(&vv.rgb, &l.rgb);
            prop_assert_eq!(&vv.objects, &l.objects);
        }

        #[test]
        fn quarter_turns_move_rectangles_exactly(rects in proptest::collection::vec(rect_strategy(30.0, 20.0), 1..6), k in 0u32..4) {
            let l = scene(30, 20, &rects);
            let r = rotate90(&l, k);
            prop_assert_eq!(r.grasps.len(), l.grasps.len());
            prop_assert_eq!(r.objects.len(), 2);
            for (b, a) in l.grasps.iter().zip(&r.grasps) {
                let rect = b.rect().unwrap();
                let mut c = Point::new(rect.cx, rect.cy);
                let (mut w, mut h) = (30.0, 20.0);
                for _ in 0..k {
                    c = Point::new(h - 1.0 - c.y, c.x);
                    std::mem::swap(&mut w, &mut h);
                }
                assert_rect_moved(b, a, c, f64::from(k) * FRAC_PI_2, false);
            }
            prop_assert!(boxes_inside(&r));
        }

        #[test]
        fn small_rotations_move_rectangles_exactly(rects in proptest::collection::vec(rect_strategy(40.0, 30.0), 1..6),
                                                   deg in -15.0f64..15.0, cx in 5.0f64..35.0, cy in 5.0f64..25.0) {
            let l = scene(40, 30, &rects);
            let angle = deg.to_radians();
            let centre = Point::new(cx, cy);
            let r = rotate_about(&l, angle, centre, &LabelRules::default());
            let (s, c) = angle.sin_cos();
            let mut kept = r.grasps.iter();
            for b in &l.grasps {
                let rect = b.rect().unwrap();
                let (dx, dy) = (rect.cx - cx, rect.cy - cy);
                let moved = Point::new(cx + c * dx - s * dy, cy + s * dx + c * dy);
                let inside = (0.0..=39.0).contains(&moved.x) && (0.0..=29.0).contains(&moved.y);
                if inside {
                    let a = kept.next().expect("a grasp whose centre stays inside is kept");
                    assert_rect_moved(b, a, moved, angle, false);
                }
            }
            prop_assert!(kept.next().is_none(), "grasps leaving the image are dropped");
            prop_assert!(boxes_inside(&r));
            prop_assert_eq!(r.rgb.dimensions(), (40, 30));
        }
    }
}
