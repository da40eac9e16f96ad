//! Post-processing cost of one busy frame: 100 object detections and 1000 grasp detections
//! over the 31 VMRD classes (target: well under a millisecond a frame), with grasps
//! clustered as a network emits them, and in the worst case for NMS (random angles).
//!
//! `cargo bench -p mtgrasp-scene --bench postprocess`

use criterion::{Criterion, criterion_group, criterion_main};
use mtgrasp_data::VMRD_CLASSES;
use mtgrasp_geometry::{BBox, GraspRect};
use mtgrasp_scene::{GraspDet, ObjectDet, PostprocessConfig, postprocess};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// A one-hot-ish class distribution peaking at `class`.
fn probs(rng: &mut ChaCha8Rng, n: usize, class: usize) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n).map(|_| rng.random_range(0.0..0.02)).collect();
    v[class] = rng.random_range(0.6..1.0);
    v
}

/// How the raw grasp detections of an object are spread.
#[derive(Clone, Copy)]
enum Spread {
    /// As a network emits them: around 3 grasp modes per object, each fired by many
    /// anchors with a few pixels and degrees of jitter (NMS suppresses most).
    Clustered,
    /// Worst case for greedy NMS: anywhere on the object at any angle, so that almost
    /// nothing is suppressed and every candidate is compared with many kept grasps.
    Random,
}

/// One 608x608 frame: 20 objects of random classes, each detected 5 times with jitter
/// (100 object detections, some with a CC class), and 50 grasp detections per object
/// (1000).
fn frame(seed: u64, spread: Spread) -> (Vec<ObjectDet>, Vec<GraspDet>) {
    let c = VMRD_CLASSES.len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let centres: Vec<(f64, f64, f64, f64, usize)> = (0..20)
        .map(|_| {
            (
                rng.random_range(60.0..550.0),
                rng.random_range(60.0..550.0),
                rng.random_range(40.0..200.0),
                rng.random_range(40.0..200.0),
                rng.random_range(0..c),
            )
        })
        .collect();
    // Three grasp modes per object, centres relative to the object's.
    let modes: Vec<Vec<GraspRect>> = centres
        .iter()
        .map(|&(_, _, w, h, _)| {
            (0..3)
                .map(|_| {
                    GraspRect::new(
                        rng.random_range(-w / 3.0..w / 3.0),
                        rng.random_range(-h / 3.0..h / 3.0),
                        rng.random_range(30.0..80.0),
                        rng.random_range(10.0..30.0),
                        rng.random_range(0.0..std::f64::consts::PI),
                    )
                })
                .collect()
        })
        .collect();
    let objects = (0..100)
        .map(|i| {
            let (x, y, w, h, class) = centres[i % centres.len()];
            let j = |rng: &mut ChaCha8Rng| rng.random_range(-8.0..8.0);
            let mut cc: Vec<f32> = (0..=c).map(|_| rng.random_range(0.0..0.3)).collect();
            if rng.random_bool(0.3) {
                cc[centres[(i + 1) % centres.len()].4] = 0.9;
            }
            ObjectDet {
                bbox: BBox::from_centre(x + j(&mut rng), y + j(&mut rng), w, h),
                objectness: rng.random_range(0.05..1.0),
                class_probs: probs(&mut rng, c, class),
                fc: (0..=c).map(|_| rng.random_range(0.0..0.3)).collect(),
                cc,
            }
        })
        .collect();
    let grasps = (0..1000)
        .map(|i| {
            let k = i % centres.len();
            let (x, y, w, h, class) = centres[k];
            let rect = match spread {
                Spread::Clustered => {
                    let m = modes[k][rng.random_range(0..3)];
                    GraspRect::new(
                        x + m.cx + rng.random_range(-6.0..6.0),
                        y + m.cy + rng.random_range(-6.0..6.0),
                        m.width * rng.random_range(0.85..1.15),
                        m.height * rng.random_range(0.85..1.15),
                        m.angle + rng.random_range(-0.15..0.15),
                    )
                }
                Spread::Random => GraspRect::new(
                    x + rng.random_range(-w / 2.0..w / 2.0),
                    y + rng.random_range(-h / 2.0..h / 2.0),
                    rng.random_range(20.0..80.0),
                    rng.random_range(10.0..30.0),
                    rng.random_range(0.0..std::f64::consts::PI),
                ),
            };
            GraspDet {
                rect,
                graspability: rng.random_range(0.02..1.0),
                class_probs: probs(&mut rng, c, class),
            }
        })
        .collect();
    (objects, grasps)
}

fn bench(c: &mut Criterion) {
    let names: Vec<String> = VMRD_CLASSES.iter().map(|s| s.to_string()).collect();
    let cfg = PostprocessConfig::default();
    for (label, spread) in [
        ("clustered", Spread::Clustered),
        ("random angles (worst case)", Spread::Random),
    ] {
        let (objects, grasps) = frame(7, spread);
        let scene = postprocess(&objects, &grasps, &names, &cfg).expect("valid detections");
        println!(
            "{label}: {} objects + {} grasps in; {} objects ({} with a grasp), {} grasps, {} relations out",
            objects.len(),
            grasps.len(),
            scene.objects.len(),
            scene.objects.iter().filter(|o| o.grasp.is_some()).count(),
            scene.grasps.len(),
            scene.relations.len()
        );
        c.bench_function(
            &format!("postprocess 100 objects + 1000 grasps, {label}"),
            |b| b.iter(|| postprocess(black_box(&objects), black_box(&grasps), &names, &cfg)),
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
