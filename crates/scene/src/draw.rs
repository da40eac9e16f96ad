//! Annotated pictures of scenes, pick plans and ground-truth samples.
//!
//! Conventions of every picture:
//! - object boxes in a colour per class, labelled `index: class score` (a score only for
//!   predictions);
//! - a grasp rectangle as the field draws it: the two **opening** edges (`p0 -> p1` and
//!   `p2 -> p3`, the direction in which the gripper opens, length = opening width) in
//!   **red** ([`OPENING_COLOUR`]), the two **jaw** edges (`p1 -> p2`, `p3 -> p0`, where the
//!   gripper plates sit, length = jaw size) in **blue** ([`JAW_COLOUR`]). Each object's
//!   paired grasp is drawn at full strength, the other grasps faint; in GD-only scenes
//!   (no objects) the best grasp, the one Cornell scores, is drawn at full strength;
//! - relations as gold arrows from the object on top (child) to the one under it
//!   (parent);
//! - the pick order as numbers 1, 2, ... in white discs at the left of the objects' labels.
//!
//! Text uses DejaVu Sans embedded in the `dejavu` crate: no system fonts. Line widths and
//! text size scale with the image (2 px and 16 px for 640x480). Pixel `(i, j)` is the
//! point `(x = i, y = j)` of the 0-based pixel coordinates used everywhere, so a
//! horizontal edge at `y = 85` covers row 85.

use crate::plan::PickPlan;
use crate::scene::Scene;
use ab_glyph::{FontRef, PxScale};
use image::{Rgb, RgbImage};
use mtgrasp_data::Sample;
use mtgrasp_geometry::{BBox, Point};

/// Colour of a grasp's opening edges (`p0 -> p1`, `p2 -> p3`).
pub const OPENING_COLOUR: Rgb<u8> = Rgb([255, 0, 0]);
/// Colour of a grasp's jaw edges (`p1 -> p2`, `p3 -> p0`).
pub const JAW_COLOUR: Rgb<u8> = Rgb([0, 0, 255]);
/// Colour of relation arrows (child -> parent).
pub const ARROW_COLOUR: Rgb<u8> = Rgb([255, 200, 0]);

/// Box colours, chosen per class; none is pure red or blue so grasps stay readable.
const PALETTE: [Rgb<u8>; 10] = [
    Rgb([0, 200, 0]),
    Rgb([255, 140, 0]),
    Rgb([0, 200, 200]),
    Rgb([200, 0, 200]),
    Rgb([160, 210, 0]),
    Rgb([255, 105, 180]),
    Rgb([0, 140, 120]),
    Rgb([170, 90, 40]),
    Rgb([150, 110, 255]),
    Rgb([230, 230, 230]),
];

/// Sizes and strengths of what is drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawStyle {
    /// Line width in pixels; `None` scales with the image (`min(w, h) / 240`, 2 to 8).
    pub line_width: Option<f32>,
    /// Text height in pixels; `None` scales with the image (`min(w, h) / 30`, 12 to 48).
    pub font_size: Option<f32>,
    /// Opacity of the grasps that are not paired with an object, in `[0, 1]`.
    pub other_grasp_alpha: f32,
    /// At most this many of those grasps are drawn, best first.
    pub max_other_grasps: usize,
}

impl Default for DrawStyle {
    fn default() -> Self {
        Self {
            line_width: None,
            font_size: None,
            other_grasp_alpha: 0.35,
            max_other_grasps: 30,
        }
    }
}

/// Pixel-level drawing with clipping and alpha, on top of an `RgbImage`.
struct Painter<'a> {
    img: &'a mut RgbImage,
    line: f64,
    font_px: f32,
    font: Option<FontRef<'static>>,
}

impl<'a> Painter<'a> {
    fn new(img: &'a mut RgbImage, style: &DrawStyle) -> Self {
        let short = img.width().min(img.height()) as f32;
        let line = style.line_width.unwrap_or((short / 240.0).clamp(2.0, 8.0));
        let font_px = style.font_size.unwrap_or((short / 30.0).clamp(12.0, 48.0));
        Self {
            img,
            line: f64::from(line.max(1.0)),
            font_px: font_px.max(6.0),
            // The embedded font is a known-good TTF; without it only text is skipped.
            font: FontRef::try_from_slice(dejavu::sans::regular()).ok(),
        }
    }

    /// The pixel range `[lo, hi]` of `[a, b]` clipped to `0..n`, or `None` if empty.
    fn span(a: f64, b: f64, n: u32) -> Option<(u32, u32)> {
        if !(a.is_finite() && b.is_finite()) {
            return None;
        }
        let lo = a.floor().max(0.0);
        let hi = b.ceil().min(f64::from(n) - 1.0);
        (lo <= hi && hi >= 0.0).then_some((lo as u32, hi as u32))
    }

    fn blend(&mut self, x: u32, y: u32, c: Rgb<u8>, alpha: f32) {
        let p = self.img.get_pixel_mut(x, y);
        let a = alpha.clamp(0.0, 1.0);
        for k in 0..3 {
            let v = f32::from(p[k]) * (1.0 - a) + f32::from(c[k]) * a;
            p[k] = v.round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Pixels within `width / 2` of the segment `a -> b`.
    fn segment(&mut self, a: Point, b: Point, width: f64, c: Rgb<u8>, alpha: f32) {
        if !(a.is_finite() && b.is_finite()) {
            return;
        }
        let r = width / 2.0;
        let (w, h) = self.img.dimensions();
        let Some((x0, x1)) = Self::span(a.x.min(b.x) - r, a.x.max(b.x) + r, w) else {
            return;
        };
        let Some((y0, y1)) = Self::span(a.y.min(b.y) - r, a.y.max(b.y) + r, h) else {
            return;
        };
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len2 = dx * dx + dy * dy;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (f64::from(x) - a.x, f64::from(y) - a.y);
                let t = if len2 > 0.0 {
                    ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - t * dx, py - t * dy);
                if ex * ex + ey * ey <= r * r + 1e-9 {
                    self.blend(x, y, c, alpha);
                }
            }
        }
    }

    fn fill_triangle(&mut self, t: [Point; 3], c: Rgb<u8>) {
        let (w, h) = self.img.dimensions();
        let xs = t.map(|p| p.x);
        let ys = t.map(|p| p.y);
        let min = |v: [f64; 3]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |v: [f64; 3]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (Some((x0, x1)), Some((y0, y1))) = (
            Self::span(min(xs), max(xs), w),
            Self::span(min(ys), max(ys), h),
        ) else {
            return;
        };
        let edge =
            |a: Point, b: Point, x: f64, y: f64| (b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (fx, fy) = (f64::from(x), f64::from(y));
                let e = [
                    edge(t[0], t[1], fx, fy),
                    edge(t[1], t[2], fx, fy),
                    edge(t[2], t[0], fx, fy),
                ];
                if e.iter().all(|&v| v >= 0.0) || e.iter().all(|&v| v <= 0.0) {
                    self.blend(x, y, c, 1.0);
                }
            }
        }
    }

    fn fill_rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb<u8>) {
        let (w, h) = self.img.dimensions();
        let (Some((xa, xb)), Some((ya, yb))) = (Self::span(x0, x1, w), Self::span(y0, y1, h))
        else {
            return;
        };
        for y in ya..=yb {
            for x in xa..=xb {
                self.blend(x, y, c, 1.0);
            }
        }
    }

    fn fill_disc(&mut self, centre: Point, radius: f64, c: Rgb<u8>) {
        self.segment(centre, centre, 2.0 * radius, c, 1.0);
    }

    fn text_width(&self, text: &str) -> f64 {
        match &self.font {
            Some(f) => {
                f64::from(imageproc::drawing::text_size(PxScale::from(self.font_px), f, text).0)
            }
            None => 0.0,
        }
    }

    /// Text with its top-left corner at `(x, y)`.
    fn text(&mut self, x: f64, y: f64, c: Rgb<u8>, text: &str) {
        if let Some(font) = &self.font
            && x.is_finite()
            && y.is_finite()
        {
            let (x, y) = (x.clamp(-1e6, 1e6) as i32, y.clamp(-1e6, 1e6) as i32);
            imageproc::drawing::draw_text_mut(
                self.img,
                c,
                x,
                y,
                PxScale::from(self.font_px),
                font,
                text,
            );
        }
    }

    /// A label on a coloured background, just above `(x, y)` if there is room, else just
    /// below it; with `badge`, a pick-order number in a white disc at its left end.
    fn label(&mut self, x: f64, y: f64, bg: Rgb<u8>, text: &str, badge: Option<usize>) {
        let (w, _) = self.img.dimensions();
        let tw = self.text_width(text) + 4.0;
        let th = f64::from(self.font_px) * 1.2;
        let bw = if badge.is_some() { th } else { 0.0 };
        let x = x.min(f64::from(w) - tw - bw).max(0.0);
        let y = if y - th >= 0.0 { y - th } else { y.max(0.0) };
        self.fill_rect(x + bw, y, x + bw + tw - 1.0, y + th - 1.0, bg);
        let luma = 0.299 * f64::from(bg[0]) + 0.587 * f64::from(bg[1]) + 0.114 * f64::from(bg[2]);
        let fg = if luma > 140.0 {
            Rgb([0, 0, 0])
        } else {
            Rgb([255, 255, 255])
        };
        self.text(x + bw + 2.0, y + 0.1 * f64::from(self.font_px), fg, text);
        if let Some(n) = badge {
            let centre = Point::new(x + th / 2.0, y + th / 2.0);
            self.fill_disc(centre, th / 2.0, Rgb([0, 0, 0]));
            self.fill_disc(centre, th / 2.0 - 1.5, Rgb([255, 255, 255]));
            let digits = n.to_string();
            let dw = self.text_width(&digits);
            self.text(
                centre.x - dw / 2.0,
                y + 0.1 * f64::from(self.font_px),
                Rgb([0, 0, 0]),
                &digits,
            );
        }
    }

    fn bbox(&mut self, b: &BBox, c: Rgb<u8>) {
        let k = b.corners();
        for i in 0..4 {
            self.segment(k[i], k[(i + 1) % 4], self.line, c, 1.0);
        }
    }

    /// A grasp rectangle: opening edges red, jaw edges blue.
    fn grasp(&mut self, k: &[Point; 4], width: f64, alpha: f32) {
        // Jaws first so the opening edges, the ones that matter most, stay on top.
        self.segment(k[1], k[2], width, JAW_COLOUR, alpha);
        self.segment(k[3], k[0], width, JAW_COLOUR, alpha);
        self.segment(k[0], k[1], width, OPENING_COLOUR, alpha);
        self.segment(k[2], k[3], width, OPENING_COLOUR, alpha);
    }

    /// An arrow from `from` to `to`, head at `to`.
    fn arrow(&mut self, from: Point, to: Point) {
        let len = from.dist(&to);
        if len.is_nan() || len < 1.0 {
            return;
        }
        let (ux, uy) = ((to.x - from.x) / len, (to.y - from.y) / len);
        let head = (4.0 * self.line + 6.0).min(len);
        let base = Point::new(to.x - ux * head, to.y - uy * head);
        let half = head * 0.5;
        self.segment(from, base, self.line, ARROW_COLOUR, 1.0);
        self.fill_triangle(
            [
                to,
                Point::new(base.x - uy * half, base.y + ux * half),
                Point::new(base.x + uy * half, base.y - ux * half),
            ],
            ARROW_COLOUR,
        );
    }
}

/// The box colour of a class (stable: a hash of its lower-cased name).
pub fn class_colour(class: &str) -> Rgb<u8> {
    // FNV-1a.
    let mut h: u32 = 0x811c_9dc5;
    for b in class.trim().to_lowercase().bytes() {
        h ^= u32::from(b);
        h = h.wrapping_mul(0x0100_0193);
    }
    PALETTE[h as usize % PALETTE.len()]
}

/// Draws a post-processed scene on `img` (see the module documentation), and the pick
/// order of `plan` when given.
pub fn draw_scene(img: &mut RgbImage, scene: &Scene, plan: Option<&PickPlan>, style: &DrawStyle) {
    let mut p = Painter::new(img, style);
    let thin = (p.line * 0.5).max(1.0);
    for g in scene.grasps.iter().take(style.max_other_grasps) {
        p.grasp(&g.corners, thin, style.other_grasp_alpha);
    }
    if scene.objects.is_empty()
        && let Some(best) = scene.grasps.first()
    {
        p.grasp(&best.corners, p.line, 1.0);
    }
    for o in &scene.objects {
        p.bbox(&o.bbox, class_colour(&o.class));
    }
    for o in &scene.objects {
        if let Some(g) = &o.grasp {
            p.grasp(&g.corners, p.line, 1.0);
        }
    }
    for r in &scene.relations {
        if let (Some(c), Some(par)) = (scene.objects.get(r.child), scene.objects.get(r.parent)) {
            p.arrow(c.bbox.centre(), par.bbox.centre());
        }
    }
    for (i, o) in scene.objects.iter().enumerate() {
        let text = format!("{i}: {} {:.2}", o.class, o.score);
        let step = plan.and_then(|p| p.order.iter().position(|&k| k == i));
        p.label(
            o.bbox.xmin,
            o.bbox.ymin,
            class_colour(&o.class),
            &text,
            step.map(|n| n + 1),
        );
    }
}

/// Draws a ground-truth sample on `img`: boxes labelled `index: class` (`classes` names
/// the sample's class indices), positive grasps in full colour, negative ones (Cornell
/// `cneg`) faint, and the labelled relations as arrows child -> parent.
pub fn draw_sample(img: &mut RgbImage, sample: &Sample, classes: &[String], style: &DrawStyle) {
    let mut p = Painter::new(img, style);
    let thin = (p.line * 0.5).max(1.0);
    for g in sample.grasps.iter().filter(|g| !g.positive) {
        p.grasp(&g.corners, thin, style.other_grasp_alpha);
    }
    let name = |c: usize| {
        classes
            .get(c)
            .cloned()
            .unwrap_or_else(|| format!("class {c}"))
    };
    for o in &sample.objects {
        p.bbox(&o.bbox, class_colour(&name(o.class)));
    }
    for g in sample.grasps.iter().filter(|g| g.positive) {
        p.grasp(&g.corners, p.line, 1.0);
    }
    // Relations from both sides of the labels, each (child, parent) once.
    let mut edges: Vec<(u32, u32)> = Vec::new();
    for o in &sample.objects {
        edges.extend(o.parents.iter().map(|&par| (o.index, par)));
        edges.extend(o.children.iter().map(|&c| (c, o.index)));
    }
    edges.sort_unstable();
    edges.dedup();
    for (child, parent) in edges {
        if let (Some(c), Some(par)) = (sample.object(child), sample.object(parent)) {
            p.arrow(c.bbox.centre(), par.bbox.centre());
        }
    }
    for o in &sample.objects {
        let class = name(o.class);
        p.label(
            o.bbox.xmin,
            o.bbox.ymin,
            class_colour(&class),
            &format!("{}: {class}", o.index),
            None,
        );
    }
}

/// Encodes an image as PNG bytes.
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, image::ImageError> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png)?;
    Ok(buf.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Relation;
    use crate::plan::{Target, plan_pick};
    use crate::scene::{SceneGrasp, SceneObject};
    use mtgrasp_data::{GraspAnn, ObjectAnn};
    use mtgrasp_geometry::GraspRect;
    use std::path::PathBuf;

    const GREY: Rgb<u8> = Rgb([128, 128, 128]);

    fn style() -> DrawStyle {
        DrawStyle {
            line_width: Some(3.0),
            font_size: Some(12.0),
            ..Default::default()
        }
    }

    fn one_object(angle: f64) -> Scene {
        let g = GraspRect::new(100.0, 100.0, 80.0, 30.0, angle);
        Scene {
            objects: vec![SceneObject {
                bbox: BBox::new(20.0, 20.0, 180.0, 180.0),
                class: "cup".into(),
                score: 0.9,
                grasp: Some(SceneGrasp::from_rect(&g, 0.8, Some("cup".into()))),
                children: vec![],
                parents: vec![],
            }],
            grasps: vec![],
            relations: vec![],
            dropped_relations: vec![],
        }
    }

    #[test]
    fn opening_edges_red_jaw_edges_blue() {
        let mut img = RgbImage::from_pixel(200, 200, GREY);
        draw_scene(&mut img, &one_object(0.0), None, &style());
        // Corners (60, 85) (140, 85) (140, 115) (60, 115): opening edges horizontal.
        assert_eq!(*img.get_pixel(100, 85), OPENING_COLOUR);
        assert_eq!(*img.get_pixel(100, 115), OPENING_COLOUR);
        assert_eq!(*img.get_pixel(140, 100), JAW_COLOUR);
        assert_eq!(*img.get_pixel(60, 100), JAW_COLOUR);
        // Inside the rectangle, and the box edge, keep their colours.
        assert_eq!(*img.get_pixel(100, 100), GREY);
        assert_eq!(*img.get_pixel(20, 120), class_colour("cup"));
        assert_eq!(*img.get_pixel(100, 180), class_colour("cup"));
    }

    #[test]
    fn rotated_grasp_swaps_the_screen_edges() {
        // Opening along +y: opening edges become vertical.
        let mut img = RgbImage::from_pixel(200, 200, GREY);
        draw_scene(
            &mut img,
            &one_object(std::f64::consts::FRAC_PI_2),
            None,
            &style(),
        );
        assert_eq!(*img.get_pixel(85, 100), OPENING_COLOUR);
        assert_eq!(*img.get_pixel(115, 100), OPENING_COLOUR);
        assert_eq!(*img.get_pixel(100, 60), JAW_COLOUR);
        assert_eq!(*img.get_pixel(100, 140), JAW_COLOUR);
    }

    #[test]
    fn other_grasps_are_faint() {
        let mut s = Scene::default();
        let far = GraspRect::new(50.0, 150.0, 60.0, 20.0, 0.0);
        let best = GraspRect::new(150.0, 50.0, 60.0, 20.0, 0.0);
        s.grasps = vec![
            SceneGrasp::from_rect(&best, 0.9, None),
            SceneGrasp::from_rect(&far, 0.5, None),
        ];
        let mut img = RgbImage::from_pixel(200, 200, GREY);
        draw_scene(&mut img, &s, None, &style());
        // GD-only: the best grasp at full strength ...
        assert_eq!(*img.get_pixel(150, 40), OPENING_COLOUR);
        // ... the other one blended: reddish but not red.
        let p = *img.get_pixel(50, 140);
        assert!(p[0] > 150 && p[0] < 255 && p[1] < 128, "{p:?}");
    }

    #[test]
    fn arrows_and_order_numbers() {
        let mut s = one_object(0.0);
        s.objects[0].grasp = None;
        s.objects.push(SceneObject {
            bbox: BBox::new(120.0, 120.0, 190.0, 190.0),
            class: "apple".into(),
            score: 0.8,
            grasp: None,
            children: vec![],
            parents: vec![],
        });
        s.relations.push(Relation {
            parent: 0,
            child: 1,
            score: 0.9,
        });
        let plan = plan_pick(&s, "x", &Target::Index(0), None).unwrap();
        assert_eq!(plan.order, vec![1, 0]);
        let mut img = RgbImage::from_pixel(200, 200, GREY);
        draw_scene(&mut img, &s, Some(&plan), &style());
        // The arrow runs from the apple's centre (155, 155) to the cup's (100, 100).
        assert_eq!(*img.get_pixel(130, 130), ARROW_COLOUR);
        // The head (filled) just before the tip.
        assert_eq!(*img.get_pixel(103, 103), ARROW_COLOUR);
        // Badges: a white disc with dark digits at the left end of each label; the cup's
        // label is 14.4 px high above its box, so the disc is centred at (27.2, 12.8).
        let count = |img: &RgbImage, pred: &dyn Fn(Rgb<u8>) -> bool| {
            (19..36)
                .flat_map(|x| (5..21).map(move |y| (x, y)))
                .filter(|&(x, y)| pred(*img.get_pixel(x, y)))
                .count()
        };
        let whites = count(&img, &|p| p == Rgb([255, 255, 255]));
        let darks = count(&img, &|p| p[0] < 60 && p[1] < 60 && p[2] < 60);
        assert!(whites > 40 && darks > 10, "whites {whites} darks {darks}");
        // Without a plan: no badge.
        let mut plain = RgbImage::from_pixel(200, 200, GREY);
        draw_scene(&mut plain, &s, None, &style());
        assert_eq!(count(&plain, &|p| p == Rgb([255, 255, 255])), 0);
    }

    #[test]
    fn labels_render_text() {
        let mut img = RgbImage::from_pixel(200, 200, GREY);
        draw_scene(&mut img, &one_object(0.0), None, &style());
        // The label sits above the box (y in 5..20) on the class colour, with dark text.
        let bg = class_colour("cup");
        let row: Vec<Rgb<u8>> = (20..80).map(|x| *img.get_pixel(x, 12)).collect();
        assert!(row.contains(&bg));
        assert!(row.iter().any(|p| p != &bg && p != &GREY), "no text pixels");
    }

    #[test]
    fn sample_drawing_uses_the_same_convention() {
        let g = GraspRect::new(100.0, 100.0, 80.0, 30.0, 0.0);
        let sample = Sample {
            id: "00001".into(),
            image_path: PathBuf::from("x.jpg"),
            depth_path: None,
            size: None,
            objects: vec![
                ObjectAnn {
                    index: 1,
                    class: 0,
                    bbox: BBox::new(20.0, 20.0, 180.0, 180.0),
                    difficult: false,
                    parents: vec![],
                    children: vec![2],
                },
                ObjectAnn {
                    index: 2,
                    class: 1,
                    bbox: BBox::new(150.0, 150.0, 199.0, 199.0),
                    difficult: false,
                    parents: vec![1],
                    children: vec![],
                },
            ],
            grasps: vec![
                GraspAnn {
                    corners: g.corners(),
                    object: Some(1),
                    positive: true,
                },
                GraspAnn {
                    corners: g.translated(0.0, 1000.0).corners(),
                    object: Some(1),
                    positive: false,
                },
            ],
            object_key: None,
        };
        let mut img = RgbImage::from_pixel(200, 200, GREY);
        let classes = vec!["box".to_string(), "apple".to_string()];
        draw_sample(&mut img, &sample, &classes, &style());
        assert_eq!(*img.get_pixel(100, 85), OPENING_COLOUR);
        assert_eq!(*img.get_pixel(60, 100), JAW_COLOUR);
        assert_eq!(*img.get_pixel(20, 120), class_colour("box"));
        // Arrow from (174.5, 174.5) to (100, 100).
        assert_eq!(*img.get_pixel(150, 150), ARROW_COLOUR);
    }

    #[test]
    fn drawing_out_of_bounds_and_nan_does_not_panic() {
        let mut s = one_object(0.3);
        s.objects[0].bbox = BBox::new(-1e12, -5.0, 1e12, 1e9);
        s.objects.push(SceneObject {
            bbox: BBox::new(f64::NAN, 0.0, 5.0, 5.0),
            ..s.objects[0].clone()
        });
        s.grasps.push(SceneGrasp::from_rect(
            &GraspRect::new(1e15, -1e15, 5.0, 5.0, 0.0),
            0.1,
            None,
        ));
        s.relations.push(Relation {
            parent: 0,
            child: 1,
            score: 0.5,
        });
        let mut img = RgbImage::from_pixel(3, 2, GREY);
        draw_scene(&mut img, &s, None, &DrawStyle::default());
        let mut empty = RgbImage::new(0, 0);
        draw_scene(&mut empty, &s, None, &DrawStyle::default());
    }
}
