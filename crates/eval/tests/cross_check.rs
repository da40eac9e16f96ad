//! Cross-check of the metrics against an independent, deliberately naive implementation
//! of SPEC section 4, on many seeded random ground truths and prediction sets.
//!
//! Nothing here calls the crate's (or geometry's) computations: rectangles are rebuilt
//! with the reference's `points2label` arithmetic (arctan of the slope, in degrees), the
//! polygon overlap is found by collecting vertices inside the other polygon and edge
//! crossings and taking the area of their convex hull (not by clipping), the raster IoU
//! (GR-ConvNet's rule) tests every pixel with the classic crossing test plus an on-edge
//! test, and AP is summed from its definition. Geometry types are used only to *build* the inputs.
//!
//! Exact agreement needs the data to stay clear of the thresholds (an IoU of exactly 0.25
//! could round either way in two correct implementations): the generators redraw any
//! value within 1e-7 of a threshold, as judged by the naive code.

// The naive code is written with plain index loops on purpose.
#![allow(clippy::needless_range_loop)]

use mtgrasp_data::{Dataset, DatasetFormat, GraspAnn, ObjectAnn, Sample};
use mtgrasp_eval::{
    ApMethod, CornellOptions, IouKind, RectMetric, VmrdOptions, evaluate_cornell, evaluate_vmrd,
};
use mtgrasp_geometry::{BBox, Point};
use mtgrasp_scene::{PairedGrasp, PredGrasp, PredObject, PredRelation, PredictionRecord};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------------------
// naive geometry

type Quad = [[f64; 2]; 4];

/// The reference's `points2label`: centre, width, height, angle in degrees (arctan).
#[derive(Debug, Clone, Copy)]
struct Label {
    cx: f64,
    cy: f64,
    w: f64,
    h: f64,
    deg: f64,
}

fn label(p: &Quad) -> Label {
    Label {
        cx: (p[0][0] + p[2][0]) / 2.0,
        cy: (p[0][1] + p[2][1]) / 2.0,
        w: ((p[1][0] - p[0][0]).powi(2) + (p[1][1] - p[0][1]).powi(2)).sqrt(),
        h: ((p[1][0] - p[2][0]).powi(2) + (p[1][1] - p[2][1]).powi(2)).sqrt(),
        deg: ((p[1][1] - p[0][1]) / (p[1][0] - p[0][0])).atan() / std::f64::consts::PI * 180.0,
    }
}

/// Corners of the rebuilt rectangle, counter-clockwise in maths axes.
fn label_polygon(l: &Label) -> Vec<[f64; 2]> {
    let t = l.deg.to_radians();
    let (ux, uy) = (t.cos() * l.w / 2.0, t.sin() * l.w / 2.0);
    let (vx, vy) = (-t.sin() * l.h / 2.0, t.cos() * l.h / 2.0);
    vec![
        [l.cx - ux - vx, l.cy - uy - vy],
        [l.cx + ux - vx, l.cy + uy - vy],
        [l.cx + ux + vx, l.cy + uy + vy],
        [l.cx - ux + vx, l.cy - uy + vy],
    ]
}

fn shoelace(p: &[[f64; 2]]) -> f64 {
    let mut s = 0.0;
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        s += a[0] * b[1] - a[1] * b[0];
    }
    (s / 2.0).abs()
}

/// Whether `q` lies inside (or on) the convex polygon `p`, either orientation.
fn inside(p: &[[f64; 2]], q: [f64; 2]) -> bool {
    let (mut pos, mut neg) = (false, false);
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        let c = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]);
        if c > 1e-9 {
            pos = true;
        }
        if c < -1e-9 {
            neg = true;
        }
    }
    !(pos && neg)
}

/// Crossing point of segments `a0-a1` and `b0-b1`, if they cross.
fn crossing(a0: [f64; 2], a1: [f64; 2], b0: [f64; 2], b1: [f64; 2]) -> Option<[f64; 2]> {
    let d = (a1[0] - a0[0]) * (b1[1] - b0[1]) - (a1[1] - a0[1]) * (b1[0] - b0[0]);
    if d.abs() < 1e-12 {
        return None;
    }
    let t = ((b0[0] - a0[0]) * (b1[1] - b0[1]) - (b0[1] - a0[1]) * (b1[0] - b0[0])) / d;
    let u = ((b0[0] - a0[0]) * (a1[1] - a0[1]) - (b0[1] - a0[1]) * (a1[0] - a0[0])) / d;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u))
        .then(|| [a0[0] + t * (a1[0] - a0[0]), a0[1] + t * (a1[1] - a0[1])])
}

/// Area of the overlap of two convex polygons: the hull of the vertices inside the other
/// polygon and the edge crossings, ordered by angle around their mean.
fn overlap_area(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let mut pts: Vec<[f64; 2]> = Vec::new();
    pts.extend(a.iter().copied().filter(|&q| inside(b, q)));
    pts.extend(b.iter().copied().filter(|&q| inside(a, q)));
    for i in 0..a.len() {
        for j in 0..b.len() {
            if let Some(x) = crossing(a[i], a[(i + 1) % a.len()], b[j], b[(j + 1) % b.len()]) {
                pts.push(x);
            }
        }
    }
    if pts.len() < 3 {
        return 0.0;
    }
    let mx = pts.iter().map(|p| p[0]).sum::<f64>() / pts.len() as f64;
    let my = pts.iter().map(|p| p[1]).sum::<f64>() / pts.len() as f64;
    pts.sort_by(|p, q| {
        let ap = (p[1] - my).atan2(p[0] - mx);
        let aq = (q[1] - my).atan2(q[0] - mx);
        ap.partial_cmp(&aq).unwrap()
    });
    shoelace(&pts)
}

fn exact_iou(a: &Label, b: &Label) -> f64 {
    let (pa, pb) = (label_polygon(a), label_polygon(b));
    let inter = overlap_area(&pa, &pb);
    inter / (a.w * a.h + b.w * b.h - inter)
}

/// GR-ConvNet's loader: ground-truth corners rounded to whole pixels, halves to even.
fn rounded(q: &Quad) -> Quad {
    q.map(|[x, y]| [x.round_ties_even(), y.round_ties_even()])
}

/// Pixels (integer x, y >= 0) in or on the quadrilateral as given: the classic crossing
/// test, plus points on an edge (collinear and between its ends) or at a vertex.
fn pixels(q: &Quad) -> Vec<(i64, i64)> {
    let xmin = q
        .iter()
        .map(|p| p[0])
        .fold(f64::INFINITY, f64::min)
        .max(0.0) as i64;
    let ymin = q
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        .max(0.0) as i64;
    let xmax = q
        .iter()
        .map(|p| p[0])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil() as i64;
    let ymax = q
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil() as i64;
    let mut out = Vec::new();
    for y in ymin..=ymax {
        for x in xmin..=xmax {
            let (px, py) = (x as f64, y as f64);
            let mut odd = false;
            let mut boundary = false;
            for i in 0..4 {
                let (a, b) = (q[i], q[(i + 1) % 4]);
                if (a[1] > py) != (b[1] > py) {
                    let xi = a[0] + (py - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
                    if px < xi {
                        odd = !odd;
                    }
                }
                let cross = (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]);
                let between = (a[0].min(b[0])..=a[0].max(b[0])).contains(&px)
                    && (a[1].min(b[1])..=a[1].max(b[1])).contains(&py);
                if cross == 0.0 && between {
                    boundary = true;
                }
            }
            if odd || boundary {
                out.push((x, y));
            }
        }
    }
    out
}

/// GR-ConvNet's raster IoU: the predicted quadrilateral as given, the labelled one rounded.
fn raster_iou(pred: &Quad, gt: &Quad) -> f64 {
    let (la, lb) = (pixels(pred), pixels(&rounded(gt)));
    let set: std::collections::HashSet<(i64, i64)> = la.iter().copied().collect();
    let inter = lb.iter().filter(|p| set.contains(p)).count();
    let union = la.len() + lb.len() - inter;
    if inter == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

/// GR-ConvNet's angle of `p0 -> p1`, anticlockwise, degrees.
fn raster_deg(q: &Quad) -> f64 {
    (-(q[1][1] - q[0][1])).atan2(q[1][0] - q[0][0]).to_degrees()
}

/// The reference's angle test: `|d| % 180 < 30 or > 150` (for a threshold of 30).
fn angle_ok(a: &Label, b: &Label, threshold: f64) -> bool {
    let d = (a.deg - b.deg).abs() % 180.0;
    d < threshold || d > 180.0 - threshold
}

/// Distance of the pair from the thresholds; small = ambiguous.
fn margin(pred: &Quad, gt: &Quad, iou_thr: f64, raster: bool) -> f64 {
    let (a, b) = (label(pred), label(gt));
    let d = if raster {
        (raster_deg(pred) - raster_deg(&rounded(gt))).abs() % 180.0
    } else {
        (a.deg - b.deg).abs() % 180.0
    };
    // the raster IoU is a ratio of pixel counts, the same in any correct implementation
    let iou = if raster { 1.0 } else { exact_iou(&a, &b) };
    [(iou - iou_thr).abs(), (d - 30.0).abs(), (d - 150.0).abs()]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

fn rect_match(pred: &Quad, gt: &Quad, iou_thr: f64, raster: bool) -> bool {
    if raster {
        // GR-ConvNet's angle test passes at 30 degrees; no pair is that close (`margin`)
        let d = (raster_deg(pred) - raster_deg(&rounded(gt))).abs() % 180.0;
        return (d <= 30.0 || d >= 150.0) && raster_iou(pred, gt) > iou_thr;
    }
    let (p, g) = (label(pred), label(gt));
    angle_ok(&p, &g, 30.0) && exact_iou(&p, &g) > iou_thr
}

fn voc_box_iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0]) + 1.0).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1]) + 1.0).max(0.0);
    let inter = iw * ih;
    let ua = (a[2] - a[0] + 1.0) * (a[3] - a[1] + 1.0);
    let ub = (b[2] - b[0] + 1.0) * (b[3] - b[1] + 1.0);
    inter / (ua + ub - inter)
}

// ---------------------------------------------------------------------------------------
// random inputs

fn random_quad(rng: &mut ChaCha8Rng, cx: f64, cy: f64, w: f64, h: f64, jitter: f64) -> Quad {
    let t: f64 = rng.random_range(-3.2..3.2);
    let (ux, uy) = (t.cos() * w / 2.0, t.sin() * w / 2.0);
    let (vx, vy) = (-t.sin() * h / 2.0, t.cos() * h / 2.0);
    let mut q = [
        [cx - ux - vx, cy - uy - vy],
        [cx + ux - vx, cy + uy - vy],
        [cx + ux + vx, cy + uy + vy],
        [cx - ux + vx, cy - uy + vy],
    ];
    for p in &mut q {
        p[0] += rng.random_range(-jitter..=jitter);
        p[1] += rng.random_range(-jitter..=jitter);
    }
    q
}

/// A prediction near `gt`: moved, turned, resized (maybe matching, maybe not).
fn near_quad(rng: &mut ChaCha8Rng, gt: &Quad) -> Quad {
    let l = label(gt);
    let dx = rng.random_range(-0.5..0.5) * l.w;
    let dy = rng.random_range(-0.5..0.5) * l.h;
    let turn: f64 = rng.random_range(-45f64..45.0).to_radians();
    let s: f64 = rng.random_range(0.6..1.5);
    let t = l.deg.to_radians() + turn;
    let (cx, cy, w, h) = (l.cx + dx, l.cy + dy, l.w * s, l.h * s);
    let (ux, uy) = (t.cos() * w / 2.0, t.sin() * w / 2.0);
    let (vx, vy) = (-t.sin() * h / 2.0, t.cos() * h / 2.0);
    let q = [
        [cx - ux - vx, cy - uy - vy],
        [cx + ux - vx, cy + uy - vy],
        [cx + ux + vx, cy + uy + vy],
        [cx - ux + vx, cy - uy + vy],
    ];
    // a half turn of the corner order is the same grasp
    if rng.random_bool(0.5) {
        [q[2], q[3], q[0], q[1]]
    } else {
        q
    }
}

fn to_points(q: &Quad) -> [Point; 4] {
    q.map(|[x, y]| Point::new(x, y))
}

/// A random Cornell-like set and predictions that stay clear of the thresholds.
fn cornell_case(seed: u64, iou_thr: f64, raster: bool) -> (Dataset, Vec<PredictionRecord>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_images = rng.random_range(15..40);
    let mut samples = Vec::new();
    let mut preds = Vec::new();
    for i in 0..n_images {
        let id = format!("pcd{:04}", 100 + i);
        let n_pos = rng.random_range(0..6usize); // 0: no positive at all
        let mut grasps: Vec<GraspAnn> = Vec::new();
        let mut positives: Vec<Quad> = Vec::new();
        for _ in 0..n_pos {
            let (w, h) = (rng.random_range(15.0..70.0), rng.random_range(8.0..35.0));
            let (cx, cy) = (
                rng.random_range(150.0..450.0),
                rng.random_range(150.0..350.0),
            );
            let q = random_quad(&mut rng, cx, cy, w, h, 1.5);
            positives.push(q);
            grasps.push(GraspAnn {
                corners: to_points(&q),
                object: None,
                positive: true,
            });
        }
        for _ in 0..rng.random_range(0..3) {
            let q = random_quad(&mut rng, 300.0, 240.0, 40.0, 20.0, 1.0);
            grasps.push(GraspAnn {
                corners: to_points(&q),
                object: None,
                positive: false,
            });
        }
        samples.push(Sample {
            id: id.clone(),
            image_path: format!("{id}r.png").into(),
            depth_path: None,
            size: Some((640, 480)),
            objects: vec![],
            grasps,
            object_key: None,
        });
        if rng.random_bool(0.1) {
            continue; // no record
        }
        let n_pred = if rng.random_bool(0.05) {
            0
        } else {
            rng.random_range(1..4)
        };
        let mut rec_grasps = Vec::new();
        for r in 0..n_pred {
            let quad = loop {
                let q = if !positives.is_empty() && rng.random_bool(0.7) {
                    let gt = positives[rng.random_range(0..positives.len())];
                    near_quad(&mut rng, &gt)
                } else {
                    let (w, h) = (rng.random_range(15.0..70.0), rng.random_range(8.0..35.0));
                    random_quad(&mut rng, 300.0, 240.0, w, h, 0.0)
                };
                if positives
                    .iter()
                    .all(|g| margin(&q, g, iou_thr, raster) > 1e-7)
                {
                    break q;
                }
            };
            rec_grasps.push(PredGrasp {
                corners: quad,
                score: 1.0 - r as f32 * 0.1,
                class: None,
            });
        }
        preds.push(PredictionRecord {
            image: id,
            grasps: rec_grasps,
            ..Default::default()
        });
    }
    preds.shuffle(&mut rng);
    let ds = Dataset {
        format: DatasetFormat::Cornell,
        root: "cornell".into(),
        classes: vec![],
        samples,
    };
    (ds, preds)
}

/// Naive Cornell accuracy: per image, correct flags.
fn naive_cornell(
    ds: &Dataset,
    preds: &[PredictionRecord],
    iou_thr: f64,
    top_k: usize,
    raster: bool,
) -> Vec<bool> {
    let mut out = Vec::new();
    for s in &ds.samples {
        let mut correct = false;
        for r in preds {
            if r.image != s.id {
                continue;
            }
            for g in r.grasps.iter().take(top_k) {
                for gt in s.grasps.iter().filter(|g| g.positive) {
                    let q = gt.corners.map(|p| [p.x, p.y]);
                    if rect_match(&g.corners, &q, iou_thr, raster) {
                        correct = true;
                    }
                }
            }
        }
        out.push(correct);
    }
    out
}

#[test]
fn cornell_accuracy_agrees_with_naive_implementation() {
    let mut some_right = 0;
    let mut some_wrong = 0;
    for seed in 0..60u64 {
        let iou_thr = [0.25, 0.3, 0.35][seed as usize % 3];
        let top_k = 1 + (seed as usize / 3) % 2;
        let (ds, preds) = cornell_case(seed, iou_thr, false);
        let options = CornellOptions {
            metric: RectMetric {
                iou_threshold: iou_thr,
                ..RectMetric::default()
            },
            top_k,
        };
        let report = evaluate_cornell(&ds, &preds, &options, None).unwrap();
        let naive = naive_cornell(&ds, &preds, iou_thr, top_k, false);
        let main: Vec<bool> = report.per_image.iter().map(|r| r.correct).collect();
        assert_eq!(main, naive, "seed {seed}");
        let n_correct = naive.iter().filter(|&&c| c).count();
        assert_eq!(report.correct, n_correct, "seed {seed}");
        assert_eq!(report.accuracy, n_correct as f64 / naive.len() as f64);
        some_right += n_correct;
        some_wrong += naive.len() - n_correct;
    }
    // the generator must exercise both outcomes, or the test proves little
    assert!(
        some_right > 200 && some_wrong > 200,
        "{some_right} / {some_wrong}"
    );
}

#[test]
fn cornell_raster_accuracy_agrees_with_naive_implementation() {
    let mut outcomes = [0usize; 2];
    for seed in 100..115u64 {
        let (ds, preds) = cornell_case(seed, 0.25, true);
        let options = CornellOptions {
            metric: RectMetric {
                iou: IouKind::Raster,
                ..RectMetric::default()
            },
            top_k: 1,
        };
        let report = evaluate_cornell(&ds, &preds, &options, None).unwrap();
        let naive = naive_cornell(&ds, &preds, 0.25, 1, true);
        let main: Vec<bool> = report.per_image.iter().map(|r| r.correct).collect();
        assert_eq!(main, naive, "seed {seed}");
        for c in naive {
            outcomes[usize::from(c)] += 1;
        }
    }
    assert!(outcomes[0] > 30 && outcomes[1] > 30, "{outcomes:?}");
}

// ---------------------------------------------------------------------------------------
// VMRD

const CLASSES: [&str; 5] = ["box", "banana", "notebook", "apple", "watch"];

/// A random VMRD-like set (classes 0..4 used, "watch" never) and predictions.
fn vmrd_case(seed: u64) -> (Dataset, Vec<PredictionRecord>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_images = rng.random_range(5..25);
    let mut samples = Vec::new();
    let mut preds = Vec::new();
    // distinct scores for every detection of the case, handed out at random
    let mut scores: Vec<f32> = (1..=2000).map(|k| k as f32 / 2001.0).collect();
    scores.shuffle(&mut rng);
    let mut next_score = move || scores.pop().unwrap_or(0.5);
    for i in 0..n_images {
        let id = format!("{:05}", i + 1);
        let n_obj = rng.random_range(1..=5usize);
        let mut objects: Vec<ObjectAnn> = Vec::new();
        let mut grasps: Vec<GraspAnn> = Vec::new();
        for k in 0..n_obj {
            let (x0, y0) = (
                rng.random_range(0..500) as f64,
                rng.random_range(0..380) as f64,
            );
            let (w, h) = (
                rng.random_range(30..140) as f64,
                rng.random_range(30..100) as f64,
            );
            let bbox = BBox::new(x0, y0, x0 + w, y0 + h);
            let index = k as u32 + 1;
            objects.push(ObjectAnn {
                index,
                class: rng.random_range(0..4usize),
                bbox,
                difficult: rng.random_bool(0.1),
                parents: vec![],
                children: vec![],
            });
            let n_grasps = if rng.random_bool(0.2) {
                0
            } else {
                rng.random_range(1..4)
            };
            for _ in 0..n_grasps {
                let cx = x0 + rng.random_range(0.3..0.7) * w;
                let cy = y0 + rng.random_range(0.3..0.7) * h;
                let (gw, gh) = (
                    rng.random_range(0.3..0.8) * w,
                    rng.random_range(0.15..0.4) * h,
                );
                let q = random_quad(&mut rng, cx, cy, gw, gh, 1.0);
                grasps.push(GraspAnn {
                    corners: to_points(&q),
                    object: Some(index),
                    positive: true,
                });
            }
        }
        // relations: i below j with probability 0.35; sometimes only one side listed
        for a in 0..n_obj {
            for b in a + 1..n_obj {
                if rng.random_bool(0.35) {
                    let (lower, upper) = if rng.random_bool(0.5) { (a, b) } else { (b, a) };
                    let (li, ui) = (objects[lower].index, objects[upper].index);
                    if rng.random_bool(0.9) {
                        objects[lower].children.push(ui);
                    }
                    if rng.random_bool(0.9) {
                        objects[upper].parents.push(li);
                    }
                }
            }
        }
        let sample = Sample {
            id: id.clone(),
            image_path: format!("JPEGImages/{id}.jpg").into(),
            depth_path: None,
            size: Some((640, 480)),
            objects: objects.clone(),
            grasps: grasps.clone(),
            object_key: None,
        };
        samples.push(sample);
        if rng.random_bool(0.1) {
            continue; // no record
        }

        let gt_quads = |index: u32| -> Vec<Quad> {
            grasps
                .iter()
                .filter(|g| g.object == Some(index))
                .map(|g| g.corners.map(|p| [p.x, p.y]))
                .collect()
        };
        let all_quads: Vec<Quad> = grasps
            .iter()
            .map(|g| g.corners.map(|p| [p.x, p.y]))
            .collect();
        let mut dets: Vec<PredObject> = Vec::new();
        let make_det = |rng: &mut ChaCha8Rng, target: Option<&ObjectAnn>| -> PredObject {
            let class = match target {
                Some(o) if rng.random_bool(0.9) => o.class,
                _ => rng.random_range(0..5usize),
            };
            // box: jittered around the target, or anywhere; redrawn near IoU 0.5
            let bbox = loop {
                let b = match target {
                    Some(o) => {
                        let (w, h) = (o.bbox.width(), o.bbox.height());
                        let j = |rng: &mut ChaCha8Rng, s: f64| rng.random_range(-0.3..0.3) * s;
                        [
                            o.bbox.xmin + j(rng, w),
                            o.bbox.ymin + j(rng, h),
                            o.bbox.xmax + j(rng, w),
                            o.bbox.ymax + j(rng, h),
                        ]
                    }
                    None => {
                        let (x0, y0) = (rng.random_range(0.0..500.0), rng.random_range(0.0..380.0));
                        [
                            x0,
                            y0,
                            x0 + rng.random_range(20.0..150.0),
                            y0 + rng.random_range(20.0..100.0),
                        ]
                    }
                };
                let clear = objects.iter().all(|o| {
                    let ob = [o.bbox.xmin, o.bbox.ymin, o.bbox.xmax, o.bbox.ymax];
                    (voc_box_iou(b, ob) - 0.5).abs() > 1e-7
                });
                if b[2] > b[0] && b[3] > b[1] && clear {
                    break b;
                }
            };
            // grasp: none, near one of the target's, or random; redrawn near a threshold
            let grasp = if rng.random_bool(0.1) {
                None
            } else {
                let quad = loop {
                    let own = target.map(|o| gt_quads(o.index)).unwrap_or_default();
                    let q = if !own.is_empty() && rng.random_bool(0.75) {
                        let pick = rng.random_range(0..own.len());
                        near_quad(rng, &own[pick])
                    } else {
                        let cx = (bbox[0] + bbox[2]) / 2.0;
                        let cy = (bbox[1] + bbox[3]) / 2.0;
                        random_quad(rng, cx, cy, 40.0, 15.0, 0.0)
                    };
                    if all_quads.iter().all(|g| margin(&q, g, 0.25, false) > 1e-7) {
                        break q;
                    }
                };
                Some(PairedGrasp {
                    corners: quad,
                    score: 0.9,
                })
            };
            PredObject {
                bbox,
                class: CLASSES[class].to_string(),
                score: 0.0,
                grasp,
                children: vec![],
                parents: vec![],
            }
        };
        for o in &objects {
            if rng.random_bool(0.75) {
                dets.push(make_det(&mut rng, Some(o)));
            }
            if rng.random_bool(0.2) {
                dets.push(make_det(&mut rng, Some(o))); // duplicate
            }
        }
        for _ in 0..rng.random_range(0..3) {
            dets.push(make_det(&mut rng, None));
        }
        for d in &mut dets {
            d.score = if rng.random_bool(0.05) {
                0.004 + next_score() * 0.005
            } else {
                next_score()
            };
        }
        dets.shuffle(&mut rng);
        let mut relations = Vec::new();
        for a in 0..dets.len() {
            for b in 0..dets.len() {
                if a != b && rng.random_bool(0.25) {
                    relations.push(PredRelation {
                        parent: a,
                        child: b,
                        score: next_score(),
                    });
                }
            }
        }
        preds.push(PredictionRecord {
            image: id,
            grasps: vec![],
            objects: dets,
            relations,
        });
    }
    let ds = Dataset {
        format: DatasetFormat::Vmrd,
        root: "vmrd".into(),
        classes: CLASSES.iter().map(|c| c.to_string()).collect(),
        samples,
    };
    (ds, preds)
}

/// A detection as the naive code keeps it.
#[derive(Clone)]
struct NDet {
    class: usize,
    score: f32,
    bbox: [f64; 4],
    grasp: Option<Quad>,
}

fn record_for<'a>(preds: &'a [PredictionRecord], id: &str) -> Option<&'a PredictionRecord> {
    preds.iter().find(|r| r.image == id)
}

fn class_of(name: &str) -> usize {
    CLASSES.iter().position(|c| *c == name).unwrap()
}

/// Best first, by repeated selection of the maximum (earliest on ties).
fn sorted_desc<T: Clone>(items: &[T], key: impl Fn(&T) -> f32) -> Vec<T> {
    let mut left: Vec<T> = items.to_vec();
    let mut out = Vec::new();
    while !left.is_empty() {
        let mut best = 0;
        for k in 1..left.len() {
            if key(&left[k]) > key(&left[best]) {
                best = k;
            }
        }
        out.push(left.remove(best));
    }
    out
}

/// Score filter and per-image cap: the reference's detections of each image.
fn naive_detections(ds: &Dataset, preds: &[PredictionRecord], o: &VmrdOptions) -> Vec<Vec<NDet>> {
    ds.samples
        .iter()
        .map(|s| {
            let Some(r) = record_for(preds, &s.id) else {
                return vec![];
            };
            let all: Vec<NDet> = r
                .objects
                .iter()
                .filter(|d| d.score > o.min_score)
                .map(|d| NDet {
                    class: class_of(&d.class),
                    score: d.score,
                    bbox: d.bbox,
                    grasp: d.grasp.as_ref().map(|g| g.corners),
                })
                .collect();
            let sorted = sorted_desc(&all, |d| d.score);
            if sorted.len() > o.max_per_image {
                sorted[..o.max_per_image].to_vec() // scores are distinct
            } else {
                sorted
            }
        })
        .collect()
}

/// AP from its definition: sum over rank k of (recall gain at k) x (best precision at
/// any rank >= k).
fn naive_all_point(flags: &[bool], npos: usize) -> f64 {
    let n = flags.len();
    let mut rec = vec![0.0; n];
    let mut prec = vec![0.0; n];
    let mut tp = 0;
    for k in 0..n {
        if flags[k] {
            tp += 1;
        }
        rec[k] = tp as f64 / npos as f64;
        prec[k] = tp as f64 / (k + 1) as f64;
    }
    let mut ap = 0.0;
    let mut prev = 0.0;
    for k in 0..n {
        if rec[k] > prev {
            let best = (k..n).map(|j| prec[j]).fold(0.0, f64::max);
            ap += (rec[k] - prev) * best;
            prev = rec[k];
        }
    }
    ap
}

/// 11-point AP from its definition (tp / fp flags; a detection may be neither).
fn naive_eleven_point(tp: &[bool], fp: &[bool], npos: usize) -> f64 {
    let (mut ctp, mut cfp) = (0usize, 0usize);
    let mut pts = Vec::new();
    for k in 0..tp.len() {
        ctp += usize::from(tp[k]);
        cfp += usize::from(fp[k]);
        let p = if ctp + cfp == 0 {
            0.0
        } else {
            ctp as f64 / (ctp + cfp) as f64
        };
        pts.push((ctp as f64 / npos as f64, p));
    }
    let mut ap = 0.0;
    for i in 0..11 {
        let t = i as f64 * 0.1;
        let best = pts
            .iter()
            .filter(|(r, _)| *r >= t)
            .map(|(_, p)| *p)
            .fold(None, |m: Option<f64>, p| Some(m.map_or(p, |m| m.max(p))));
        ap += best.unwrap_or(0.0) / 11.0;
    }
    ap
}

/// Naive mAPg per class (SPEC section 4 and the reference's loops).
fn naive_ap_g(ds: &Dataset, dets: &[Vec<NDet>], o: &VmrdOptions) -> Vec<Option<f64>> {
    (0..ds.classes.len())
        .map(|c| {
            let mut flags: Vec<(f32, bool)> = Vec::new();
            let mut counted = 0;
            let mut present = 0;
            for (s, image_dets) in ds.samples.iter().zip(dets) {
                let gts: Vec<&ObjectAnn> = s.objects.iter().filter(|g| g.class == c).collect();
                present += gts.len();
                let cd: Vec<&NDet> = image_dets.iter().filter(|d| d.class == c).collect();
                if cd.is_empty() {
                    if o.count_all_ground_truth {
                        counted += gts.len();
                    }
                    continue;
                }
                counted += gts.len();
                let mut used = vec![false; cd.len()];
                let mut good = vec![false; cd.len()];
                for gt in &gts {
                    let gt_box = [gt.bbox.xmin, gt.bbox.ymin, gt.bbox.xmax, gt.bbox.ymax];
                    let quads: Vec<Quad> = s
                        .grasps
                        .iter()
                        .filter(|g| g.positive && g.object == Some(gt.index))
                        .map(|g| g.corners.map(|p| [p.x, p.y]))
                        .collect();
                    for j in 0..cd.len() {
                        if used[j] || voc_box_iou(cd[j].bbox, gt_box) <= 0.5 {
                            continue;
                        }
                        let ok = if quads.is_empty() {
                            o.box_only_for_objects_without_grasps
                        } else {
                            match &cd[j].grasp {
                                Some(g) => quads.iter().any(|q| rect_match(g, q, 0.25, false)),
                                None => false,
                            }
                        };
                        if ok {
                            used[j] = true;
                            good[j] = true;
                            break;
                        } else if o.consume_on_box_match {
                            used[j] = true;
                            break;
                        }
                    }
                }
                for j in 0..cd.len() {
                    flags.push((cd[j].score, good[j]));
                }
            }
            let ranked = sorted_desc(&flags, |f| f.0);
            if o.skip_classes_without_ground_truth && present == 0 {
                None
            } else if ranked.is_empty() {
                Some(0.0)
            } else if counted == 0 {
                None
            } else {
                let f: Vec<bool> = ranked.iter().map(|r| r.1).collect();
                Some(naive_all_point(&f, counted))
            }
        })
        .collect()
}

/// Naive voc_eval per class.
fn naive_ap_od(ds: &Dataset, dets: &[Vec<NDet>]) -> Vec<Option<f64>> {
    (0..ds.classes.len())
        .map(|c| {
            let npos: usize = ds
                .samples
                .iter()
                .map(|s| {
                    s.objects
                        .iter()
                        .filter(|g| g.class == c && !g.difficult)
                        .count()
                })
                .sum();
            let mut all: Vec<(f32, usize, [f64; 4])> = Vec::new();
            for (i, image_dets) in dets.iter().enumerate() {
                for d in image_dets.iter().filter(|d| d.class == c) {
                    all.push((d.score, i, d.bbox));
                }
            }
            let ranked = sorted_desc(&all, |d| d.0);
            let mut seen: Vec<Vec<bool>> = ds
                .samples
                .iter()
                .map(|s| vec![false; s.objects.len()])
                .collect();
            let (mut tp, mut fp) = (vec![], vec![]);
            for (_, i, b) in &ranked {
                let s = &ds.samples[*i];
                let mut ovmax = f64::NEG_INFINITY;
                let mut jmax = usize::MAX;
                for (g, o) in s.objects.iter().enumerate() {
                    if o.class == c {
                        let ov =
                            voc_box_iou(*b, [o.bbox.xmin, o.bbox.ymin, o.bbox.xmax, o.bbox.ymax]);
                        if ov > ovmax {
                            ovmax = ov;
                            jmax = g;
                        }
                    }
                }
                let (mut t, mut f) = (false, false);
                if ovmax > 0.5 {
                    if !s.objects[jmax].difficult {
                        if !seen[*i][jmax] {
                            t = true;
                            seen[*i][jmax] = true;
                        } else {
                            f = true;
                        }
                    }
                } else {
                    f = true;
                }
                tp.push(t);
                fp.push(f);
            }
            (npos > 0).then(|| naive_eleven_point(&tp, &fp, npos))
        })
        .collect()
}

/// Naive relations: (tp, fp, gt pairs, images correct).
fn naive_relations(ds: &Dataset, preds: &[PredictionRecord]) -> (usize, usize, usize, usize) {
    let (mut tp, mut fp, mut gt, mut ok) = (0, 0, 0, 0);
    for s in &ds.samples {
        let n = s.objects.len();
        let pairs = n * (n.max(1) - 1) / 2;
        gt += pairs;
        let (mut itp, mut ifp) = (0, 0);
        if let Some(r) = record_for(preds, &s.id) {
            let dets: Vec<usize> = (0..r.objects.len())
                .filter(|&k| r.objects[k].score > 0.5)
                .collect();
            let mut used = vec![false; n];
            let mut matched: Vec<Option<usize>> = Vec::new();
            for &k in &dets {
                let d = &r.objects[k];
                let mut best: Option<(f64, usize)> = None;
                for (g, o) in s.objects.iter().enumerate() {
                    let ov =
                        voc_box_iou(d.bbox, [o.bbox.xmin, o.bbox.ymin, o.bbox.xmax, o.bbox.ymax]);
                    if !used[g]
                        && o.class == class_of(&d.class)
                        && ov > 0.5
                        && best.is_none_or(|(m, _)| ov > m)
                    {
                        best = Some((ov, g));
                    }
                }
                if let Some((_, g)) = best {
                    used[g] = true;
                }
                matched.push(best.map(|(_, g)| g));
            }
            for x in 0..dets.len() {
                for y in x + 1..dets.len() {
                    let (kx, ky) = (dets[x], dets[y]);
                    // 1 = x under y, 2 = x on y, 3 = none; strongest listed relation wins
                    let mut label = 3;
                    let mut best = f32::NEG_INFINITY;
                    for rel in &r.relations {
                        let l = if rel.parent == kx && rel.child == ky {
                            1
                        } else if rel.parent == ky && rel.child == kx {
                            2
                        } else {
                            continue;
                        };
                        if rel.score > best {
                            best = rel.score;
                            label = l;
                        }
                    }
                    match (matched[x], matched[y]) {
                        (Some(gx), Some(gy)) => {
                            let (ox, oy) = (&s.objects[gx], &s.objects[gy]);
                            let truth = if ox.children.contains(&oy.index) {
                                1
                            } else if ox.parents.contains(&oy.index) {
                                2
                            } else {
                                3
                            };
                            if truth == label {
                                itp += 1;
                            } else {
                                ifp += 1;
                            }
                        }
                        _ => ifp += 1,
                    }
                }
            }
        }
        tp += itp;
        fp += ifp;
        if ifp == 0 && itp == pairs {
            ok += 1;
        }
    }
    (tp, fp, gt, ok)
}

fn mean(v: &[Option<f64>]) -> Option<f64> {
    let d: Vec<f64> = v.iter().flatten().copied().collect();
    (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64)
}

fn assert_close(main: Option<f64>, naive: Option<f64>, what: &str) {
    match (main, naive) {
        (Some(a), Some(b)) => assert!((a - b).abs() < 1e-9, "{what}: {a} vs {b}"),
        (a, b) => assert_eq!(a, b, "{what}"),
    }
}

#[test]
fn vmrd_map_g_od_and_relations_agree_with_naive_implementation() {
    let mut positives = 0;
    let mut undefined = 0;
    let mut differs_by_quirk = 0;
    for seed in 0..40u64 {
        let (ds, preds) = vmrd_case(seed);
        let cap = if seed % 4 == 3 { 3 } else { 100 };
        let mut map_g_by_quirk = Vec::new();
        for quirks in 0..16u32 {
            let o = VmrdOptions {
                max_per_image: cap,
                consume_on_box_match: quirks & 1 != 0,
                count_all_ground_truth: quirks & 2 != 0,
                skip_classes_without_ground_truth: quirks & 4 != 0,
                box_only_for_objects_without_grasps: quirks & 8 != 0,
                ..VmrdOptions::default()
            };
            let report = evaluate_vmrd(&ds, &preds, &o, None).unwrap();
            let dets = naive_detections(&ds, &preds, &o);
            let ap_g = naive_ap_g(&ds, &dets, &o);
            for (c, naive) in ap_g.iter().enumerate() {
                let what = format!("seed {seed} quirks {quirks:04b} class {c} ap_g");
                assert_close(report.per_class[c].ap_g, *naive, &what);
            }
            assert_close(
                report.map_g,
                mean(&ap_g),
                &format!("seed {seed} quirks {quirks:04b} map_g"),
            );
            map_g_by_quirk.push(report.map_g);
            positives += report
                .per_class
                .iter()
                .map(|c| c.true_positives_g)
                .sum::<usize>();
            undefined += ap_g.iter().filter(|a| a.is_none()).count();
            if quirks == 0 {
                let ap_od = naive_ap_od(&ds, &dets);
                for (c, naive) in ap_od.iter().enumerate() {
                    assert_close(
                        report.per_class[c].ap_od,
                        *naive,
                        &format!("seed {seed} class {c} ap_od"),
                    );
                }
                assert_close(report.map_od, mean(&ap_od), &format!("seed {seed} map_od"));
                let (tp, fp, gt, ok) = naive_relations(&ds, &preds);
                let rel = &report.relations;
                assert_eq!(
                    (
                        rel.true_positives,
                        rel.false_positives,
                        rel.ground_truth_pairs,
                        rel.images_correct
                    ),
                    (tp, fp, gt, ok),
                    "seed {seed} relations"
                );
                assert_eq!(report.ia, ok as f64 / ds.samples.len() as f64);
            }
        }
        if map_g_by_quirk.windows(2).any(|w| w[0] != w[1]) {
            differs_by_quirk += 1;
        }
    }
    // the cases must exercise matches, undefined classes and the quirks
    assert!(positives > 500, "{positives}");
    assert!(undefined > 20, "{undefined}");
    assert!(differs_by_quirk > 20, "{differs_by_quirk}");
}

#[test]
fn ap_methods_agree_with_naive_definitions_on_random_curves() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..500 {
        let n = rng.random_range(0..30);
        let tp: Vec<bool> = (0..n).map(|_| rng.random_bool(0.5)).collect();
        let fp: Vec<bool> = tp.iter().map(|&t| !t && rng.random_bool(0.9)).collect();
        let npos = tp.iter().filter(|&&t| t).count() + rng.random_range(1..5);
        let (rec, prec) = mtgrasp_eval::precision_recall(&tp, &fp, npos);
        let e = mtgrasp_eval::voc_ap(&rec, &prec, ApMethod::Voc07ElevenPoint);
        assert!((e - naive_eleven_point(&tp, &fp, npos)).abs() < 1e-12);
        let fp_all: Vec<bool> = tp.iter().map(|t| !t).collect();
        let (rec, prec) = mtgrasp_eval::precision_recall(&tp, &fp_all, npos);
        let a = mtgrasp_eval::voc_ap(&rec, &prec, ApMethod::AllPoint);
        assert!((a - naive_all_point(&tp, npos)).abs() < 1e-12);
    }
}
