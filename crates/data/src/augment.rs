//! Label-preserving augmentation over (RGB, optional depth, objects, grasps).
//!
//! Geometric transforms move the pixels and the labels together, exactly:
//! [`flip_horizontal`], [`flip_vertical`], [`rotate90`] (lossless pixel permutations),
//! [`rotate_about`] (a small rotation, bilinear RGB / nearest depth), and [`crop`] (a patch,
//! e.g. the paper's 360x360 Cornell crop around the grasps, [`crop_around_labels`]).
//! Photometric ones touch pixels only: [`colour_jitter`] (brightness, contrast, saturation,
//! hue) and [`depth_noise`] (Gaussian noise and random dropout). [`augment`] chains them at
//! random from an [`AugmentConfig`]; with the same seeded RNG it gives the same output.
//!
//! # Conventions and rules
//! - Coordinates are pixel indices, as everywhere in mtgrasp: `x = 0` is the centre of the
//!   first column, so an image `W` wide spans `x` in `[0, W - 1]`. A horizontal flip maps
//!   `x` to `W - 1 - x`; a quarter turn clockwise (on screen, y down) maps `(x, y)` to
//!   `(H - 1 - y, x)` and adds `pi/2` to grasp angles; a rotation by `theta` about `c`
//!   maps `p` to `c + R(theta) (p - c)` and adds `theta` to grasp angles (positive = clockwise
//!   on screen, the geometry crate's convention).
//! - Grasp corners are transformed exactly (so the rebuilt rectangle keeps its width and
//!   height and its centre moves with the image). A grasp is **kept if its centre stays
//!   inside** the output (`0 <= cx <= W - 1`, same for y); its corners may stick out.
//! - A box is transformed as the enclosing box of its four transformed corners, then
//!   **clipped** to the output; it is kept if the clipped box keeps at least
//!   [`LabelRules::min_box_visible`] of the transformed box's area (VOC "+1" pixel areas).
//! - When an object is dropped, its grasps are dropped too and the ids of dropped objects
//!   are removed from the other objects' `parents` / `children`.
//! - Pixels that come from outside the source: a crop fills them with
//!   [`LabelRules::fill_rgb`] and depth 0 ("no reading"); a rotation mirrors the image at
//!   its border (like GG-CNN's `skimage.transform.rotate(mode='symmetric')`).
//! - Depth is resampled by nearest neighbour so that holes stay holes and no depth is
//!   invented across object edges.

use crate::image_io::{DepthImage, RgbImage};
use crate::{DataError, GraspAnn, ObjectAnn, Sample};
use image::Rgb;
use mtgrasp_geometry::{BBox, Point};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// An image with its labels, the unit every augmentation works on.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    /// The colour image.
    pub rgb: RgbImage,
    /// Depth in metres, same size as `rgb`, when the sample has one.
    pub depth: Option<DepthImage>,
    /// Objects (boxes in this image's pixels).
    pub objects: Vec<ObjectAnn>,
    /// Grasp rectangles (corners in this image's pixels).
    pub grasps: Vec<GraspAnn>,
}

impl Labelled {
    /// Loads a sample's image (and depth, when it has one) with its labels.
    pub fn load(sample: &Sample) -> Result<Self, DataError> {
        let rgb = crate::image_io::load_rgb(&sample.image_path)?;
        let depth = match &sample.depth_path {
            Some(p) => Some(crate::image_io::load_depth(p)?),
            None => None,
        };
        Self::new(sample, rgb, depth)
    }

    /// A labelled image from a sample's labels and pixels already in memory. The depth
    /// must have the image's size (an error naming the depth file otherwise).
    pub fn new(
        sample: &Sample,
        rgb: RgbImage,
        depth: Option<DepthImage>,
    ) -> Result<Self, DataError> {
        if let Some(d) = &depth {
            let where_ = sample
                .depth_path
                .clone()
                .unwrap_or_else(|| sample.image_path.clone());
            d.check_shape().map_err(|m| DataError::file(&where_, m))?;
            if (d.width, d.height) != rgb.dimensions() {
                return Err(DataError::file(
                    &where_,
                    format!(
                        "depth is {}x{} but the image is {}x{}",
                        d.width,
                        d.height,
                        rgb.width(),
                        rgb.height()
                    ),
                ));
            }
        }
        Ok(Self {
            rgb,
            depth,
            objects: sample.objects.clone(),
            grasps: sample.grasps.clone(),
        })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.rgb.width()
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.rgb.height()
    }
}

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
fn map_labels(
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

/// A uniform draw in `[lo, hi)`, never panicking (NaN bounds give NaN).
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A standard normal draw (Box-Muller).
fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Colour jitter amounts, each drawn uniformly in a range around "no change".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ColourJitter {
    /// Brightness factor in `[1 - b, 1 + b]` (multiplies every channel).
    pub brightness: f64,
    /// Contrast factor in `[1 - c, 1 + c]` (about the image's mean grey).
    pub contrast: f64,
    /// Saturation factor in `[1 - s, 1 + s]` (about each pixel's grey).
    pub saturation: f64,
    /// Hue shift in `[-h, h]` turns of the colour wheel (`h <= 0.5`).
    pub hue: f64,
}

impl Default for ColourJitter {
    fn default() -> Self {
        Self {
            brightness: 0.2,
            contrast: 0.2,
            saturation: 0.2,
            hue: 0.02,
        }
    }
}

/// Concrete colour changes (the drawn values of a [`ColourJitter`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourChange {
    /// Brightness factor (1 = none).
    pub brightness: f64,
    /// Contrast factor (1 = none).
    pub contrast: f64,
    /// Saturation factor (1 = none).
    pub saturation: f64,
    /// Hue shift in turns (0 = none).
    pub hue: f64,
}

impl ColourChange {
    /// No change.
    pub const NONE: Self = Self {
        brightness: 1.0,
        contrast: 1.0,
        saturation: 1.0,
        hue: 0.0,
    };
}

impl ColourJitter {
    /// Draws concrete changes (4 draws, in the order of the fields).
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> ColourChange {
        let f = |rng: &mut R, a: f64| 1.0 + uniform(rng, -a, a);
        ColourChange {
            brightness: f(rng, self.brightness).max(0.0),
            contrast: f(rng, self.contrast).max(0.0),
            saturation: f(rng, self.saturation).max(0.0),
            hue: uniform(rng, -self.hue, self.hue),
        }
    }
}

fn luma(p: [f64; 3]) -> f64 {
    0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]
}

fn rotate_hue(p: [f64; 3], turns: f64) -> [f64; 3] {
    let (r, g, b) = (p[0] / 255.0, p[1] / 255.0, p[2] / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    if delta <= 0.0 {
        return p;
    }
    let mut hue = if max == r {
        ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        (b - r) / delta + 2.0
    } else {
        (r - g) / delta + 4.0
    } / 6.0;
    hue = (hue + turns).rem_euclid(1.0);
    let (v, s) = (max, delta / max);
    let h6 = hue * 6.0;
    let sector = h6.floor();
    let f = h6 - sector;
    let (pp, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match sector as i32 {
        0 => (v, t, pp),
        1 => (q, v, pp),
        2 => (pp, v, t),
        3 => (pp, q, v),
        4 => (t, pp, v),
        _ => (v, pp, q),
    };
    [r * 255.0, g * 255.0, b * 255.0]
}

/// Applies concrete colour changes in place, in a fixed order: brightness, contrast,
/// saturation, hue (values clamped to 0..=255 after each step).
pub fn apply_colour(rgb: &mut RgbImage, change: &ColourChange) {
    if *change == ColourChange::NONE {
        return;
    }
    let clamp = |p: [f64; 3]| p.map(|v| v.clamp(0.0, 255.0));
    // brightness first, then the contrast pivot is the mean grey after brightness
    let n = f64::from(rgb.width()) * f64::from(rgb.height());
    let mean_grey = if n > 0.0 {
        rgb.pixels()
            .map(|p| luma(p.0.map(f64::from)) * change.brightness)
            .sum::<f64>()
            / n
    } else {
        0.0
    };
    let mean_grey = mean_grey.clamp(0.0, 255.0);
    for px in rgb.pixels_mut() {
        let mut p = clamp(px.0.map(|v| f64::from(v) * change.brightness));
        p = clamp(p.map(|v| mean_grey + change.contrast * (v - mean_grey)));
        let g = luma(p);
        p = clamp(p.map(|v| g + change.saturation * (v - g)));
        if change.hue != 0.0 {
            p = clamp(rotate_hue(p, change.hue));
        }
        px.0 = p.map(|v| v.round() as u8);
    }
}

/// Draws and applies colour jitter in place.
pub fn colour_jitter<R: Rng + ?Sized>(rgb: &mut RgbImage, jitter: &ColourJitter, rng: &mut R) {
    let change = jitter.draw(rng);
    apply_colour(rgb, &change);
}

/// Depth noise in place: every reading gets Gaussian noise of `sigma` metres, and with
/// probability `dropout` becomes a hole (0). Holes stay holes. Per pixel, in row-major
/// order: one dropout draw, then (if kept and `sigma > 0`) two draws for the noise.
pub fn depth_noise<R: Rng + ?Sized>(depth: &mut DepthImage, sigma: f64, dropout: f64, rng: &mut R) {
    let sigma = if sigma.is_finite() { sigma.abs() } else { 0.0 };
    let dropout = if dropout.is_finite() {
        dropout.clamp(0.0, 1.0)
    } else {
        0.0
    };
    for v in &mut depth.data {
        if !DepthImage::is_reading(*v) {
            continue;
        }
        if dropout > 0.0 && rng.random::<f64>() < dropout {
            *v = 0.0;
            continue;
        }
        if sigma > 0.0 {
            *v = (f64::from(*v) + sigma * normal(rng)) as f32;
        }
    }
}

/// Largest crop side [`AugmentConfig::validate`] accepts, pixels.
pub const MAX_CROP: u32 = 16384;

/// The random augmentation pipeline of [`augment`], with documented defaults (the
/// training config embeds it; every field may be left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    /// Output patch `[width, height]` cut around the labels; `None` keeps the whole image.
    /// The paper crops Cornell to 360x360.
    pub crop: Option<[u32; 2]>,
    /// Largest random shift of the crop centre, pixels per axis (uniform).
    pub crop_jitter: f64,
    /// Probability of a horizontal flip.
    pub flip_horizontal: f64,
    /// Probability of a vertical flip.
    pub flip_vertical: f64,
    /// Turn by a random number (0..=3) of quarter turns. With a non-square output the
    /// width and height swap on odd turns.
    pub rotate90: bool,
    /// Largest small rotation, degrees (uniform in `[-m, m]`), about the patch centre.
    pub max_rotation_deg: f64,
    /// Colour jitter ranges.
    #[serde(alias = "color")]
    pub colour: ColourJitter,
    /// Depth Gaussian noise, metres (standard deviation).
    pub depth_noise_m: f64,
    /// Probability that a depth reading is dropped (set to 0).
    pub depth_dropout: f64,
    /// Border rules for labels and fill colour.
    pub labels: LabelRules,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        Self {
            crop: None,
            crop_jitter: 0.0,
            flip_horizontal: 0.5,
            flip_vertical: 0.5,
            rotate90: true,
            max_rotation_deg: 15.0,
            colour: ColourJitter::default(),
            depth_noise_m: 0.005,
            depth_dropout: 0.005,
            labels: LabelRules::default(),
        }
    }
}

impl AugmentConfig {
    /// A pipeline that changes nothing (no crop, no flip, no rotation, no noise).
    pub fn none() -> Self {
        Self {
            crop: None,
            crop_jitter: 0.0,
            flip_horizontal: 0.0,
            flip_vertical: 0.0,
            rotate90: false,
            max_rotation_deg: 0.0,
            colour: ColourJitter {
                brightness: 0.0,
                contrast: 0.0,
                saturation: 0.0,
                hue: 0.0,
            },
            depth_noise_m: 0.0,
            depth_dropout: 0.0,
            labels: LabelRules::default(),
        }
    }

    /// Checks every value (finite, probabilities in 0..=1, hue <= 0.5, crop sides in
    /// `1..=MAX_CROP`);
    /// the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let non_neg = [
            ("crop_jitter", self.crop_jitter),
            ("max_rotation_deg", self.max_rotation_deg),
            ("colour.brightness", self.colour.brightness),
            ("colour.contrast", self.colour.contrast),
            ("colour.saturation", self.colour.saturation),
            ("colour.hue", self.colour.hue),
            ("depth_noise_m", self.depth_noise_m),
        ];
        for (name, v) in non_neg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "augment.{name} must be a finite number >= 0, got {v}"
                ));
            }
        }
        let probs = [
            ("flip_horizontal", self.flip_horizontal),
            ("flip_vertical", self.flip_vertical),
            ("depth_dropout", self.depth_dropout),
            ("labels.min_box_visible", self.labels.min_box_visible),
        ];
        for (name, v) in probs {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("augment.{name} must be in [0, 1], got {v}"));
            }
        }
        if self.colour.hue > 0.5 {
            return Err(format!(
                "augment.colour.hue must be <= 0.5 turn, got {}",
                self.colour.hue
            ));
        }
        if let Some([w, h]) = self.crop
            && (w == 0 || h == 0 || w > MAX_CROP || h > MAX_CROP)
        {
            return Err(format!(
                "augment.crop must be between 1 and {MAX_CROP} pixels, got [{w}, {h}]"
            ));
        }
        Ok(())
    }
}

/// One random augmentation of `l` (see [`AugmentConfig`]), in this order: choose the crop
/// window around the labels (with jitter), rotate the full image by a small random angle
/// about the window centre (so no mirrored border enters the patch when the image is
/// large enough), crop, flip horizontally / vertically, quarter turns, colour jitter,
/// depth noise. Every random parameter is drawn in that order whether or not it is used,
/// so one RNG seed gives one augmentation. Errors on an invalid config.
pub fn augment<R: Rng + ?Sized>(
    l: &Labelled,
    cfg: &AugmentConfig,
    rng: &mut R,
) -> Result<Labelled, String> {
    cfg.validate()?;
    let jitter = (uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0));
    let angle = uniform(rng, -1.0, 1.0) * cfg.max_rotation_deg.to_radians();
    let hflip = rng.random::<f64>() < cfg.flip_horizontal;
    let vflip = rng.random::<f64>() < cfg.flip_vertical;
    let turns = rng.random_range(0..4u32);
    let colour = cfg.colour.draw(rng);

    let window = cfg.crop.map(|[w, h]| {
        let mut c = label_centre(l);
        c.x += jitter.0 * cfg.crop_jitter;
        c.y += jitter.1 * cfg.crop_jitter;
        crop_window_at(l, c, w, h)
    });
    let mut out = if angle != 0.0 {
        let centre = window.map(|w| w.centre()).unwrap_or_else(|| {
            Point::new(
                (f64::from(l.width()) - 1.0) / 2.0,
                (f64::from(l.height()) - 1.0) / 2.0,
            )
        });
        rotate_about(l, angle, centre, &cfg.labels)
    } else {
        l.clone()
    };
    if let Some(w) = window {
        out = crop(&out, w, &cfg.labels);
    }
    if hflip {
        out = flip_horizontal(&out);
    }
    if vflip {
        out = flip_vertical(&out);
    }
    if cfg.rotate90 && turns != 0 {
        out = rotate90(&out, turns);
    }
    apply_colour(&mut out.rgb, &colour);
    if let Some(d) = &mut out.depth {
        depth_noise(d, cfg.depth_noise_m, cfg.depth_dropout, rng);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_geometry::{GraspRect, angle_diff_mod_pi};
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::FRAC_PI_2;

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

    fn scene(w: u32, h: u32, rects: &[GraspRect]) -> Labelled {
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

    fn rect_strategy(w: f64, h: f64) -> impl Strategy<Value = GraspRect> {
        (
            1.0..w - 2.0,
            1.0..h - 2.0,
            2.0f64..30.0,
            1.0f64..15.0,
            -4.0f64..4.0,
        )
            .prop_map(|(cx, cy, gw, gh, a)| GraspRect::new(cx, cy, gw, gh, a))
    }

    fn assert_rect_moved(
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

    fn boxes_inside(l: &Labelled) -> bool {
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

    #[test]
    fn colour_jitter_keeps_size_and_none_is_identity() {
        let l = scene(8, 8, &[]);
        let mut img = l.rgb.clone();
        apply_colour(&mut img, &ColourChange::NONE);
        assert_eq!(img, l.rgb);
        let mut grey = RgbImage::from_pixel(4, 4, Rgb([100, 100, 100]));
        apply_colour(
            &mut grey,
            &ColourChange {
                hue: 0.3,
                saturation: 2.0,
                ..ColourChange::NONE
            },
        );
        assert!(
            grey.pixels().all(|p| p.0 == [100, 100, 100]),
            "grey has no hue or saturation"
        );
        let mut red = RgbImage::from_pixel(1, 1, Rgb([255, 0, 0]));
        apply_colour(
            &mut red,
            &ColourChange {
                hue: 1.0 / 3.0,
                ..ColourChange::NONE
            },
        );
        assert_eq!(
            red.get_pixel(0, 0).0,
            [0, 255, 0],
            "a third of a turn takes red to green"
        );
        let mut bright = RgbImage::from_pixel(1, 1, Rgb([100, 50, 200]));
        apply_colour(
            &mut bright,
            &ColourChange {
                brightness: 2.0,
                ..ColourChange::NONE
            },
        );
        assert_eq!(bright.get_pixel(0, 0).0, [200, 100, 255]);
    }

    #[test]
    fn depth_noise_keeps_holes() {
        let mut d = DepthImage::from_vec(100, 100, vec![1.0; 10_000]).unwrap();
        d.data[0] = 0.0;
        d.data[1] = f32::NAN;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        depth_noise(&mut d, 0.01, 0.1, &mut rng);
        assert_eq!(d.data[0], 0.0);
        assert!(d.data[1].is_nan());
        let holes = d.hole_count();
        assert!((800..1200).contains(&holes), "about 10% dropped: {holes}");
        let kept: Vec<f32> = d
            .data
            .iter()
            .copied()
            .filter(|v| DepthImage::is_reading(*v))
            .collect();
        let mean = kept.iter().sum::<f32>() / kept.len() as f32;
        let sd = (kept.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / kept.len() as f32).sqrt();
        assert!(
            (mean - 1.0).abs() < 0.001 && (sd - 0.01).abs() < 0.001,
            "{mean} {sd}"
        );
    }

    #[test]
    fn augment_is_deterministic_and_validated() {
        let l = scene(64, 48, &[GraspRect::new(30.0, 20.0, 10.0, 4.0, 0.4)]);
        let cfg = AugmentConfig {
            crop: Some([32, 32]),
            crop_jitter: 5.0,
            ..AugmentConfig::default()
        };
        let a = augment(&l, &cfg, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let b = augment(&l, &cfg, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.rgb.dimensions(), (32, 32));
        assert!(boxes_inside(&a));
        let none = augment(
            &l,
            &AugmentConfig::none(),
            &mut ChaCha8Rng::seed_from_u64(9),
        )
        .unwrap();
        assert_eq!(none, l);
        let bad = AugmentConfig {
            flip_vertical: 1.5,
            ..AugmentConfig::default()
        };
        assert!(
            augment(&l, &bad, &mut ChaCha8Rng::seed_from_u64(9))
                .unwrap_err()
                .contains("flip_vertical")
        );
        let bad = AugmentConfig {
            max_rotation_deg: f64::NAN,
            ..AugmentConfig::default()
        };
        assert!(bad.validate().is_err());
        let parsed: AugmentConfig =
            serde_json::from_str(r#"{"crop": [360, 360], "colour": {"hue": 0.1}}"#).unwrap();
        assert_eq!(parsed.crop, Some([360, 360]));
        assert_eq!(parsed.colour.brightness, 0.2);
        assert!(serde_json::from_str::<AugmentConfig>(r#"{"flip": 1}"#).is_err());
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

        #[test]
        fn random_pipeline_keeps_labels_consistent(seed in any::<u64>(), crop in prop::option::of((8u32..64, 8u32..64))) {
            let l = scene(48, 36, &[GraspRect::new(20.0, 15.0, 8.0, 3.0, 0.2), GraspRect::new(35.0, 25.0, 6.0, 3.0, 1.2)]);
            let cfg = AugmentConfig { crop: crop.map(|(w, h)| [w, h]), crop_jitter: 10.0, ..AugmentConfig::default() };
            let a = augment(&l, &cfg, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            prop_assert!(boxes_inside(&a));
            let d = a.depth.as_ref().unwrap();
            prop_assert_eq!((d.width, d.height), a.rgb.dimensions());
            let ids: BTreeSet<u32> = a.objects.iter().map(|o| o.index).collect();
            for g in &a.grasps {
                prop_assert!(g.object.is_some_and(|i| ids.contains(&i)));
                let r = g.rect().unwrap();
                prop_assert!(r.cx >= 0.0 && r.cy >= 0.0 && r.cx <= f64::from(a.width()) - 1.0 && r.cy <= f64::from(a.height()) - 1.0);
            }
            for o in &a.objects {
                prop_assert!(o.parents.iter().chain(&o.children).all(|i| ids.contains(i)));
            }
        }
    }
}
