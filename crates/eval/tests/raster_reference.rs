//! `--raster-iou` ([`IouKind::Raster`]) against GR-ConvNet's own evaluation code, on the
//! real Cornell sample (`$MTGRASP_DATA/cornell`).
//!
//! [`predictions`] perturbs every image's positive rectangles with a fixed seed: shifted
//! to an IoU near 0.25, turned to near 30 degrees, or moved, turned and resized at random,
//! with corners at full precision, whole, half or 1/64 pixels. The fixture
//! `fixtures/raster_reference.tsv` holds those predictions and, for each, what
//! `skumra/robotic-grasping`'s code (`GraspRectangles.load_from_cornell_file`,
//! `GraspRectangle.iou`, the `max_iou > 0.25` of `calculate_iou_match`, with
//! scikit-image 0.26) answers; its header says how it was produced. The test asks for the
//! same verdict on every prediction and the same pixel counts against every ground truth.

use mtgrasp_data::{Dataset, cornell};
use mtgrasp_eval::{CornellOptions, IouKind, RectMetric, evaluate_cornell};
use mtgrasp_geometry::{GraspRect, Point, RasterCanvas, raster_polygon_counts};
use mtgrasp_scene::{PredGrasp, PredictionRecord};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;

const FIXTURE: &str = include_str!("fixtures/raster_reference.tsv");
const ROUNDS: usize = 24;

macro_rules! require_data {
    () => {
        match mtgrasp_testutil::real_data("cornell") {
            Some(d) => d,
            None => return,
        }
    };
}

/// One perturbed prediction: round, image, corners.
struct Prediction {
    round: usize,
    image: String,
    corners: [Point; 4],
}

/// The seeded perturbations: `ROUNDS` predictions an image, each near one of its positive
/// rectangles.
fn predictions(ds: &Dataset) -> Vec<Prediction> {
    let mut out = Vec::new();
    for round in 0..ROUNDS {
        for (i, s) in ds.samples.iter().enumerate() {
            let mut rng =
                ChaCha8Rng::seed_from_u64(0x6752_6173 ^ ((i as u64) << 16) ^ round as u64);
            let gts: Vec<GraspRect> = s.positive_grasps().filter_map(|g| g.rect().ok()).collect();
            if gts.is_empty() {
                continue;
            }
            let gt = gts[rng.random_range(0..gts.len())];
            let sign = |rng: &mut ChaCha8Rng| if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let (along, across, turn_deg, scale) = match round % 4 {
                // IoU near 0.25: two equal rectangles shifted by 0.6 w along the opening
                0 => (
                    sign(&mut rng) * rng.random_range(0.45..0.75),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-4.0..4.0),
                    rng.random_range(0.9..1.1),
                ),
                // angle near 30 degrees
                1 => (
                    rng.random_range(-0.15..0.15),
                    rng.random_range(-0.15..0.15),
                    sign(&mut rng) * rng.random_range(25.0..35.0),
                    rng.random_range(0.8..1.2),
                ),
                _ => (
                    rng.random_range(-0.6..0.6),
                    rng.random_range(-0.6..0.6),
                    rng.random_range(-45.0..45.0),
                    rng.random_range(0.6..1.5),
                ),
            };
            let (sin, cos) = gt.angle.sin_cos();
            let (dx, dy) = (along * gt.width, across * gt.height);
            let rect = GraspRect::new(
                gt.cx + dx * cos - dy * sin,
                gt.cy + dx * sin + dy * cos,
                gt.width * scale,
                gt.height * scale * rng.random_range(0.85..1.15),
                gt.angle + f64::to_radians(turn_deg),
            );
            let mut corners = rect.corners();
            if rng.random_bool(0.5) {
                corners.rotate_left(2); // the same grasp, half a turn
            }
            let step = [0.0, 1.0, 0.5, 1.0 / 64.0][rng.random_range(0..4)];
            if step > 0.0 {
                for p in &mut corners {
                    *p = Point::new((p.x / step).round() * step, (p.y / step).round() * step);
                }
            }
            out.push(Prediction {
                round,
                image: s.id.clone(),
                corners,
            });
        }
    }
    out
}

/// A fixture row: verdict and `(intersection, union)` against each positive rectangle.
struct Expected {
    round: usize,
    image: String,
    corners: [f64; 8],
    correct: bool,
    counts: Vec<(u64, u64)>,
}

fn fixture() -> Vec<Expected> {
    FIXTURE
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .skip(1) // column names
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            assert_eq!(f.len(), 13, "{l}");
            let corners: Vec<f64> = f[2..10].iter().map(|v| v.parse().unwrap()).collect();
            Expected {
                round: f[0].parse().unwrap(),
                image: f[1].to_string(),
                corners: corners.try_into().unwrap(),
                correct: f[10] == "1",
                counts: f[12]
                    .split(',')
                    .map(|c| {
                        let (i, u) = c.split_once('/').unwrap();
                        (i.parse().unwrap(), u.parse().unwrap())
                    })
                    .collect(),
            }
        })
        .collect()
}

fn raster() -> CornellOptions {
    CornellOptions {
        metric: RectMetric {
            iou: IouKind::Raster,
            ..RectMetric::default()
        },
        top_k: 1,
    }
}

#[test]
fn perturbed_predictions_agree_with_the_reference_on_every_image() {
    let dir = require_data!();
    let ds = cornell::load(&dir).unwrap();
    assert_eq!(ds.samples.len(), 81);
    let preds = predictions(&ds);
    let expected = fixture();
    assert_eq!(preds.len(), expected.len(), "fixture out of date");
    for (p, e) in preds.iter().zip(&expected) {
        let c: Vec<f64> = p.corners.iter().flat_map(|q| [q.x, q.y]).collect();
        assert!(
            p.round == e.round && p.image == e.image && c == e.corners,
            "fixture out of date at round {} {}",
            p.round,
            p.image
        );
    }

    let options = raster();
    let (mut right, mut wrong, mut near) = (0, 0, 0);
    for round in 0..ROUNDS {
        let rows: Vec<(&Prediction, &Expected)> = preds
            .iter()
            .zip(&expected)
            .filter(|(p, _)| p.round == round)
            .collect();
        let records: Vec<PredictionRecord> = rows
            .iter()
            .map(|(p, _)| PredictionRecord {
                image: p.image.clone(),
                grasps: vec![PredGrasp {
                    corners: p.corners.map(|q| [q.x, q.y]),
                    score: 1.0,
                    class: None,
                }],
                ..Default::default()
            })
            .collect();
        let report = evaluate_cornell(&ds, &records, &options, None).unwrap();
        assert_eq!(report.per_image.len(), rows.len());
        for (r, (p, e)) in report.per_image.iter().zip(&rows) {
            assert_eq!(r.image, p.image);
            assert_eq!(
                r.correct, e.correct,
                "round {round} image {}: verdict differs from the reference",
                p.image
            );
            // and every pixel count against every positive rectangle, in file order
            let sample = ds.samples.iter().find(|s| s.id == p.image).unwrap();
            let gts: Vec<[Point; 4]> = sample.positive_grasps().map(|g| g.corners).collect();
            assert_eq!(gts.len(), e.counts.len(), "{}", p.image);
            for (k, (gt, want)) in gts.iter().zip(&e.counts).enumerate() {
                let gt = gt.map(|q| Point::new(q.x.round_ties_even(), q.y.round_ties_even()));
                let got = raster_polygon_counts(&p.corners, &gt, RasterCanvas::default());
                assert_eq!(
                    got, *want,
                    "round {round} image {} ground truth {k}",
                    p.image
                );
                let iou = options
                    .metric
                    .compare_corners(&p.corners, &gts_raw(sample, k))
                    .iou;
                let want_iou = if want.0 == 0 {
                    0.0
                } else {
                    want.0 as f64 / want.1 as f64
                };
                assert_eq!(iou, want_iou);
                if (want_iou - 0.25).abs() < 0.02 {
                    near += 1;
                }
            }
            if e.correct {
                right += 1;
            } else {
                wrong += 1;
            }
        }
    }
    println!(
        "{} predictions over {} images agree ({right} right, {wrong} wrong; {near} pairs \
         within 0.02 of IoU 0.25)",
        preds.len(),
        ds.samples.len()
    );
    // the perturbations must exercise both outcomes and the threshold
    assert!(
        right > 400 && wrong > 400 && near > 100,
        "{right} / {wrong} / {near}"
    );
}

fn gts_raw(sample: &mtgrasp_data::Sample, k: usize) -> [Point; 4] {
    sample.positive_grasps().nth(k).unwrap().corners
}

/// Writes the predictions the fixture is made from to `$MTGRASP_RASTER_PREDICTIONS`:
/// `round image x0 y0 ... x3 y3`, tab-separated (`cargo test -p mtgrasp-eval --test
/// raster_reference -- --ignored`).
#[test]
#[ignore = "writes the input of the reference run"]
fn write_reference_predictions() {
    let dir = require_data!();
    let path =
        std::env::var_os("MTGRASP_RASTER_PREDICTIONS").expect("set MTGRASP_RASTER_PREDICTIONS");
    let ds = cornell::load(&dir).unwrap();
    let mut s = String::new();
    for p in predictions(&ds) {
        let _ = write!(s, "{}\t{}", p.round, p.image);
        for q in &p.corners {
            let _ = write!(s, "\t{}\t{}", q.x, q.y);
        }
        s.push('\n');
    }
    std::fs::write(path, s).unwrap();
}
