//! Crop windows (around the labels, as GG-CNN's Cornell crop) and crops.

use super::labels::map_labels;
use super::{LabelRules, Labelled, uniform};
use crate::image_io::{DepthImage, RgbImage};
use image::Rgb;
use mtgrasp_geometry::Point;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// A rectangular patch of an image, in source pixels; it may extend past the source
/// (those pixels are filled, see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CropWindow {
    /// Source column of the patch's left column.
    pub x0: i64,
    /// Source row of the patch's top row.
    pub y0: i64,
    /// Patch width, pixels.
    pub width: u32,
    /// Patch height, pixels.
    pub height: u32,
}

impl CropWindow {
    /// The patch's centre in source pixels.
    pub fn centre(&self) -> Point {
        Point::new(
            self.x0 as f64 + (f64::from(self.width) - 1.0) / 2.0,
            self.y0 as f64 + (f64::from(self.height) - 1.0) / 2.0,
        )
    }
}

/// Cuts `window` out of the image; labels are moved by `(-x0, -y0)` and follow the rules
/// of the module doc.
pub fn crop(l: &Labelled, window: CropWindow, rules: &LabelRules) -> Labelled {
    let (w, h) = (window.width, window.height);
    let (sw, sh) = (i64::from(l.width()), i64::from(l.height()));
    let src = |x: u32, y: u32| {
        let (sx, sy) = (window.x0 + i64::from(x), window.y0 + i64::from(y));
        ((0..sw).contains(&sx) && (0..sh).contains(&sy)).then_some((sx as u32, sy as u32))
    };
    let rgb = RgbImage::from_fn(w, h, |x, y| match src(x, y) {
        Some((sx, sy)) => *l.rgb.get_pixel(sx, sy),
        None => Rgb(rules.fill_rgb),
    });
    let depth = l.depth.as_ref().map(|d| {
        let mut data = Vec::with_capacity(w as usize * h as usize);
        for y in 0..h {
            for x in 0..w {
                data.push(src(x, y).and_then(|(sx, sy)| d.get(sx, sy)).unwrap_or(0.0));
            }
        }
        DepthImage {
            width: w,
            height: h,
            data,
        }
    });
    let (dx, dy) = (window.x0 as f64, window.y0 as f64);
    let (objects, grasps) = map_labels(
        &l.objects,
        &l.grasps,
        |p| Point::new(p.x - dx, p.y - dy),
        w,
        h,
        rules,
    );
    Labelled {
        rgb,
        depth,
        objects,
        grasps,
    }
}

/// The centre of the labels: the mean of the positive grasps' centres (GG-CNN centres its
/// Cornell crop on the grasps), else of the objects' box centres, else the image centre.
pub fn label_centre(l: &Labelled) -> Point {
    let mean = |pts: &[Point]| {
        let n = pts.len() as f64;
        Point::new(
            pts.iter().map(|p| p.x).sum::<f64>() / n,
            pts.iter().map(|p| p.y).sum::<f64>() / n,
        )
    };
    let grasps: Vec<Point> = l
        .grasps
        .iter()
        .filter(|g| g.positive)
        .map(|g| {
            Point::new(
                (g.corners[0].x + g.corners[2].x) / 2.0,
                (g.corners[0].y + g.corners[2].y) / 2.0,
            )
        })
        .filter(Point::is_finite)
        .collect();
    if !grasps.is_empty() {
        return mean(&grasps);
    }
    let boxes: Vec<Point> = l
        .objects
        .iter()
        .map(|o| o.bbox.centre())
        .filter(Point::is_finite)
        .collect();
    if !boxes.is_empty() {
        return mean(&boxes);
    }
    Point::new(
        (f64::from(l.width()) - 1.0) / 2.0,
        (f64::from(l.height()) - 1.0) / 2.0,
    )
}

/// The `width x height` patch centred on `centre`, shifted to stay inside the image when
/// the image is large enough (else centred on the image, padded), as GG-CNN's Cornell
/// crop: `left = max(0, min(round(cx) - width / 2, W - width))` (integer division), the
/// same for `top`.
pub fn crop_window_at(l: &Labelled, centre: Point, width: u32, height: u32) -> CropWindow {
    let place = |c: f64, size: u32, total: u32| -> i64 {
        let (size, total) = (i64::from(size), i64::from(total));
        if size >= total {
            return -((size - total) / 2);
        }
        let c = if c.is_finite() {
            c.round() as i64
        } else {
            (total - 1) / 2
        };
        (c - size / 2).clamp(0, total - size)
    };
    CropWindow {
        x0: place(centre.x, width, l.width()),
        y0: place(centre.y, height, l.height()),
        width,
        height,
    }
}

/// The patch around the labels ([`label_centre`]), its centre shifted by up to `jitter`
/// pixels per axis (uniform) when an RNG is given; see [`crop_window_at`].
pub fn crop_around_labels<R: Rng + ?Sized>(
    l: &Labelled,
    width: u32,
    height: u32,
    jitter: f64,
    rng: Option<&mut R>,
) -> CropWindow {
    let mut c = label_centre(l);
    if let Some(rng) = rng {
        let j = if jitter.is_finite() {
            jitter.abs()
        } else {
            0.0
        };
        c.x += uniform(rng, -j, j);
        c.y += uniform(rng, -j, j);
    }
    crop_window_at(l, c, width, height)
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{assert_rect_moved, boxes_inside, scene};
    use super::*;
    use mtgrasp_geometry::GraspRect;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn crop_moves_labels_and_fills_outside() {
        let g = GraspRect::new(10.0, 8.0, 6.0, 2.0, 0.3);
        let l = scene(20, 16, &[g, GraspRect::new(18.5, 1.0, 4.0, 2.0, 0.0)]);
        let win = CropWindow {
            x0: 5,
            y0: 4,
            width: 10,
            height: 10,
        };
        let keep_all = LabelRules {
            min_box_visible: 0.0,
            ..LabelRules::default()
        };
        let c = crop(&l, win, &keep_all);
        assert_eq!(c.rgb.dimensions(), (10, 10));
        assert_eq!(c.rgb.get_pixel(0, 0), l.rgb.get_pixel(5, 4));
        assert_eq!(c.grasps.len(), 1, "the second grasp's centre is outside");
        assert_rect_moved(&l.grasps[0], &c.grasps[0], Point::new(5.0, 4.0), 0.0, false);
        // padding beyond the source
        let big = crop(
            &l,
            CropWindow {
                x0: -3,
                y0: -2,
                width: 26,
                height: 20,
            },
            &LabelRules::default(),
        );
        assert_eq!(*big.rgb.get_pixel(0, 0), Rgb([128, 128, 128]));
        assert_eq!(big.depth.as_ref().unwrap().get(0, 0), Some(0.0));
        assert_eq!(big.rgb.get_pixel(3, 2), l.rgb.get_pixel(0, 0));
        assert!(boxes_inside(&c) && boxes_inside(&big));
    }

    #[test]
    fn crop_window_follows_ggcnn() {
        let l = scene(640, 480, &[GraspRect::new(600.0, 20.0, 20.0, 10.0, 0.0)]);
        let w = crop_around_labels::<ChaCha8Rng>(&l, 360, 360, 0.0, None);
        assert_eq!((w.x0, w.y0), (280, 0), "clamped inside the image");
        let w = crop_window_at(&l, Point::new(320.0, 240.0), 608, 608);
        assert_eq!(
            (w.x0, w.y0),
            (16, -64),
            "a larger patch is centred and padded"
        );
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a = crop_around_labels(&l, 100, 100, 30.0, Some(&mut rng));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(a, crop_around_labels(&l, 100, 100, 30.0, Some(&mut rng)));
    }
}
