//! Target assignment, decoding and the loss agree: encode -> decode gives the ground truth
//! back, and the loss is at its minimum on the encoded targets.

use mtgrasp_geometry::{BBox, GraspRect, angle_diff_mod_pi};
use mtgrasp_model::targets::ideal_outputs;
use mtgrasp_model::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

const CLASSES: [&str; 4] = ["box", "banana", "apple", "cup"];

fn vmrd_cfg(size: usize) -> ModelConfig {
    ModelConfig::tiny_vmrd(size, &CLASSES)
}

/// Random labels spread over a grid so that no two share a cell (no collisions).
fn random_labels(
    rng: &mut ChaCha8Rng,
    size: usize,
    n_obj: usize,
    n_grasp: usize,
    classes: bool,
) -> Labels {
    let cell = size as f64 / 4.0;
    let mut spots: Vec<(f64, f64)> = (0..16)
        .map(|i| ((i % 4) as f64 * cell, (i / 4) as f64 * cell))
        .collect();
    let mut pick = |rng: &mut ChaCha8Rng| {
        let i = rng.random_range(0..spots.len());
        let (x, y) = spots.swap_remove(i);
        (
            x + rng.random_range(0.05..0.95) * cell,
            y + rng.random_range(0.05..0.95) * cell,
        )
    };
    let objects = (0..n_obj)
        .map(|_| {
            let (cx, cy) = pick(rng);
            let (w, h) = (
                rng.random_range(4.0..size as f64),
                rng.random_range(4.0..size as f64),
            );
            let class = rng.random_range(0..CLASSES.len());
            let parents = if rng.random_bool(0.5) {
                vec![]
            } else {
                vec![(class + 1) % 4]
            };
            ObjectLabel {
                bbox: BBox::from_centre(cx, cy, w, h),
                class,
                parent_classes: parents,
                child_classes: vec![(class + 2) % 4, (class + 3) % 4],
            }
        })
        .collect();
    let grasps = (0..n_grasp)
        .map(|_| {
            let (cx, cy) = pick(rng);
            GraspLabel {
                rect: GraspRect::new(
                    cx,
                    cy,
                    rng.random_range(3.0..size as f64 / 2.0),
                    rng.random_range(2.0..size as f64 / 4.0),
                    rng.random_range(-PI..PI),
                ),
                class: classes.then(|| rng.random_range(0..CLASSES.len())),
            }
        })
        .collect();
    Labels { objects, grasps }
}

fn check_round_trip(cfg: &ModelConfig, labels: &[Labels]) {
    let dev = Device::flex();
    let targets = build_targets(labels, cfg, &dev).unwrap();
    assert_eq!(targets.dropped, 0);
    let out = ideal_outputs(&targets, cfg, 20.0, &dev).unwrap();
    let dets = decode(&out, cfg, 0.5).unwrap();
    assert_eq!(dets.len(), labels.len());
    for (l, d) in labels.iter().zip(&dets) {
        assert_eq!(d.objects.len(), l.objects.len());
        assert_eq!(d.grasps.len(), l.grasps.len());
        for o in &l.objects {
            let found = d
                .objects
                .iter()
                .find(|x| {
                    (x.bbox.xmin - o.bbox.xmin).abs() < 1e-4
                        && (x.bbox.ymin - o.bbox.ymin).abs() < 1e-4
                        && (x.bbox.xmax - o.bbox.xmax).abs() < 1e-4
                        && (x.bbox.ymax - o.bbox.ymax).abs() < 1e-4
                })
                .unwrap_or_else(|| panic!("object {o:?} not decoded back; got {:?}", d.objects));
            assert_eq!(found.class(), o.class);
            assert!(found.score() > 0.99);
            let hot =
                |v: &[f32]| -> Vec<usize> { (0..v.len() - 1).filter(|&i| v[i] > 0.5).collect() };
            assert_eq!(hot(&found.fc), o.parent_classes);
            assert_eq!(found.fc[CLASSES.len()] > 0.5, o.parent_classes.is_empty());
            let mut cc = o.child_classes.clone();
            cc.sort();
            assert_eq!(hot(&found.cc), cc);
        }
        for g in &l.grasps {
            let found = d
                .grasps
                .iter()
                .find(|x| {
                    (x.rect.cx - g.rect.cx).abs() < 1e-4 && (x.rect.cy - g.rect.cy).abs() < 1e-4
                })
                .unwrap_or_else(|| panic!("grasp {g:?} not decoded back"));
            assert!(
                (found.rect.width - g.rect.width).abs() < 1e-4,
                "{found:?} vs {g:?}"
            );
            assert!((found.rect.height - g.rect.height).abs() < 1e-4);
            assert!(angle_diff_mod_pi(found.rect.angle, g.rect.angle) < 1e-5);
            assert_eq!(found.class(), g.class);
        }
    }
}

#[test]
fn encode_then_decode_gives_the_ground_truth_back() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cfg = vmrd_cfg(96);
    for _ in 0..5 {
        let labels: Vec<Labels> = (0..3)
            .map(|_| random_labels(&mut rng, 96, 3, 4, true))
            .collect();
        check_round_trip(&cfg, &labels);
    }
    // GD-only, RG-D, three GD scales, the paper's sizes
    let mut cfg = ModelConfig::cornell_paper();
    cfg.gd.scales = vec![1, 2, 3];
    cfg.gd.size_anchors.push(vec![[33.0, 33.0]]);
    let labels: Vec<Labels> = (0..2)
        .map(|_| random_labels(&mut rng, 320, 0, 6, false))
        .collect();
    check_round_trip(&cfg, &labels);
    // the paper's VMRD layout (31 classes) at 608, through the same code
    let cfg = ModelConfig::vmrd_paper();
    let labels = vec![random_labels(&mut rng, 608, 4, 4, true)];
    check_round_trip(&cfg, &labels);
}

#[test]
fn assignment_follows_the_rules() {
    let cfg = vmrd_cfg(96);
    let dev = Device::flex();
    // A 80x80 box: best shape match is the stride-32 anchor 480 * 96/608 = 75.8.
    // A 10x10 box: the stride-8 anchor 60 * 96/608 = 9.5.
    let l = Labels {
        objects: vec![
            ObjectLabel {
                bbox: BBox::from_centre(50.0, 50.0, 80.0, 80.0),
                class: 0,
                parent_classes: vec![],
                child_classes: vec![],
            },
            ObjectLabel {
                bbox: BBox::from_centre(20.0, 70.0, 10.0, 10.0),
                class: 1,
                parent_classes: vec![],
                child_classes: vec![],
            },
        ],
        // grasp at 40 degrees: orientation anchor 45 (index 1), offset -5 degrees; the
        // scale is the one whose size anchor has the best shape IoU with 40x20.
        grasps: vec![GraspLabel {
            rect: GraspRect::new(30.0, 30.0, 40.0, 20.0, 40f64.to_radians()),
            class: Some(2),
        }],
    };
    let t = build_targets(&[l], &cfg, &dev).unwrap();
    let od: Vec<_> = t
        .assignments
        .iter()
        .filter(|a| a.head == HeadKind::Od)
        .collect();
    assert_eq!(
        (od[0].scale, od[0].anchor, od[0].cell_x, od[0].cell_y),
        (0, 1, 1, 1)
    );
    assert_eq!(
        (od[1].scale, od[1].anchor, od[1].cell_x, od[1].cell_y),
        (2, 2, 2, 8)
    );
    assert!((od[1].boxes[0] - (20.0 / 8.0 - 2.0)).abs() < 1e-12);
    assert!((od[1].boxes[2] - (10.0f64 / (60.0 * 96.0 / 608.0)).ln()).abs() < 1e-12);
    let gd: Vec<_> = t
        .assignments
        .iter()
        .filter(|a| a.head == HeadKind::Gd)
        .collect();
    let iou32 = targets::shape_iou(40.0, 20.0, 300.0 * 96.0 / 608.0, 300.0 * 96.0 / 608.0);
    let iou16 = targets::shape_iou(40.0, 20.0, 100.0 * 96.0 / 608.0, 100.0 * 96.0 / 608.0);
    let want_scale = if iou32 >= iou16 { 0 } else { 1 };
    assert_eq!(gd[0].scale, want_scale);
    assert_eq!(gd[0].anchor, 1);
    assert!((gd[0].theta - (-5f64).to_radians()).abs() < 1e-12);
}

#[test]
fn collisions_fall_back_to_the_next_anchor_then_drop() {
    let cfg = vmrd_cfg(64);
    let dev = Device::flex();
    let obj = ObjectLabel {
        bbox: BBox::from_centre(10.0, 10.0, 30.0, 30.0),
        class: 0,
        parent_classes: vec![],
        child_classes: vec![],
    };
    // 10 identical objects, 9 OD anchors: 9 placed on distinct anchors, 1 dropped
    let l = Labels {
        objects: vec![obj; 10],
        grasps: vec![],
    };
    let t = build_targets(&[l], &cfg, &dev).unwrap();
    let mut flats: Vec<usize> = t.assignments.iter().map(|a| a.flat).collect();
    assert_eq!(flats.len(), 9);
    flats.sort();
    flats.dedup();
    assert_eq!(flats.len(), 9);
    assert_eq!(t.dropped, 1);
    // grasps: same orientation, two GD scales with one size anchor each: 2 placed
    let g = GraspLabel {
        rect: GraspRect::new(10.0, 10.0, 12.0, 6.0, 0.1),
        class: Some(1),
    };
    let l = Labels {
        objects: vec![],
        grasps: vec![g.clone(), g.clone(), g],
    };
    let t = build_targets(&[l], &cfg, &dev).unwrap();
    assert_eq!(t.assignments.len(), 2);
    assert_eq!(t.dropped, 1);
    assert!(t.assignments.iter().all(|a| a.anchor == 0));
}

fn total(cfg: &ModelConfig, labels: &[Labels], out: &HeadOutputs, lc: &LossConfig) -> LossValues {
    let t = build_targets(labels, cfg, &Device::flex()).unwrap();
    loss(out, &t, lc).unwrap().values
}

#[test]
fn loss_is_near_zero_on_the_targets_and_grows_when_perturbed() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let dev = Device::flex();
    for (cfg, classes) in [
        (vmrd_cfg(64), true),
        (ModelConfig::tiny_cornell(64, InputMode::Rgd), false),
    ] {
        let labels: Vec<Labels> = (0..2)
            .map(|_| random_labels(&mut rng, 64, if classes { 3 } else { 0 }, 3, classes))
            .collect();
        let t = build_targets(&labels, &cfg, &dev).unwrap();
        let ideal = ideal_outputs(&t, &cfg, 25.0, &dev).unwrap();
        for lc in [
            LossConfig::default(),
            LossConfig {
                class_loss: ClassLoss::CrossEntropy,
                normalization: LossNormalization::SumPerImage,
                ..LossConfig::default()
            },
        ] {
            let at_min = loss(&ideal, &t, &lc).unwrap().values;
            assert!(at_min.total < 1e-4, "{at_min:?}");
            for (name, v) in at_min.named() {
                assert!((0.0..1e-4).contains(&v), "{name} = {v}");
            }
            // perturb every output by a fixed pattern: every term that has positives grows
            let perturbed = HeadOutputs {
                od: ideal
                    .od
                    .iter()
                    .map(|x| x.clone() + x.ones_like().mul_scalar(0.7))
                    .collect(),
                gd: ideal
                    .gd
                    .iter()
                    .map(|x| x.clone() - x.ones_like().mul_scalar(0.7))
                    .collect(),
            };
            let p = loss(&perturbed, &t, &lc).unwrap().values;
            assert!(p.total > 100.0 * at_min.total.max(1e-6), "{p:?}");
            assert!(p.gd_box > 1e-3 && p.gd_theta > 0.1, "{p:?}");
            if classes {
                assert!(p.od_box > 1e-3, "{p:?}");
            }
            // negate every output: every confidence-like term becomes large
            let negated = HeadOutputs {
                od: ideal.od.iter().map(|x| x.clone().neg()).collect(),
                gd: ideal.gd.iter().map(|x| x.clone().neg()).collect(),
            };
            let n = loss(&negated, &t, &lc).unwrap().values;
            assert!(n.gd_graspability > 1.0 && n.gd_no_grasp > 1.0, "{n:?}");
            if classes {
                for v in [
                    n.od_objectness,
                    n.od_no_object,
                    n.od_class,
                    n.od_fc,
                    n.od_cc,
                    n.gd_class,
                ] {
                    assert!(v > 1.0, "{n:?}");
                }
            } else {
                assert_eq!(n.od_box + n.od_class + n.gd_class, 0.0);
            }
        }
    }
}

#[test]
fn theta_loss_is_pi_periodic() {
    let cfg = vmrd_cfg(64);
    let dev = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let labels = vec![random_labels(&mut rng, 64, 1, 3, true)];
    let mut flipped = labels.clone();
    for g in &mut flipped[0].grasps {
        g.rect.angle += PI;
    }
    let net = MultiTaskNet::new(&cfg, &dev).unwrap();
    let out = net.forward(Tensor::zeros([1, 3, 64, 64], &dev)).unwrap();
    let a = total(&cfg, &labels, &out, &LossConfig::default());
    let b = total(&cfg, &flipped, &out, &LossConfig::default());
    assert!(a.gd_theta > 0.0);
    assert_eq!(a.gd_theta, b.gd_theta);
    assert_eq!(a.total, b.total);
}

#[test]
fn ignore_rule_only_removes_negatives() {
    let cfg = vmrd_cfg(64);
    let dev = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let labels = vec![random_labels(&mut rng, 64, 3, 3, true)];
    let net = MultiTaskNet::new(&cfg, &dev).unwrap();
    let out = net.forward(Tensor::zeros([1, 3, 64, 64], &dev)).unwrap();
    let plain = total(&cfg, &labels, &out, &LossConfig::default());
    let ignore = total(
        &cfg,
        &labels,
        &out,
        &LossConfig {
            ignore_iou: Some(0.0),
            ..LossConfig::default()
        },
    );
    assert_eq!(plain.od_box, ignore.od_box);
    assert_eq!(plain.gd_graspability, ignore.gd_graspability);
    assert!(plain.od_no_object.is_finite() && ignore.od_no_object.is_finite());
    // sum normalisation: removing negatives can only lower the negative term
    let sum = |ignore_iou| LossConfig {
        ignore_iou,
        normalization: LossNormalization::SumPerImage,
        ..LossConfig::default()
    };
    let a = total(&cfg, &labels, &out, &sum(None));
    let b = total(&cfg, &labels, &out, &sum(Some(0.0)));
    assert!(b.od_no_object < a.od_no_object && b.gd_no_grasp < a.gd_no_grasp);
}

#[test]
fn mismatched_outputs_and_labels_are_errors() {
    let dev = Device::flex();
    let cfg = vmrd_cfg(64);
    let net = MultiTaskNet::new(&cfg, &dev).unwrap();
    let out = net.forward(Tensor::zeros([1, 3, 64, 64], &dev)).unwrap();
    let t96 = build_targets(&[Labels::default()], &vmrd_cfg(96), &dev).unwrap();
    let e = loss(&out, &t96, &LossConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("targets expect"), "{e}");
    let bad = Labels {
        objects: vec![ObjectLabel {
            bbox: BBox::from_centre(10.0, 10.0, 5.0, 5.0),
            class: 9,
            parent_classes: vec![],
            child_classes: vec![],
        }],
        grasps: vec![],
    };
    let e = build_targets(&[Labels::default(), bad], &cfg, &dev)
        .unwrap_err()
        .to_string();
    assert!(e.contains("batch image 1") && e.contains("object 0"), "{e}");
    let nan = Labels {
        objects: vec![],
        grasps: vec![GraspLabel {
            rect: GraspRect::new(f64::NAN, 1.0, 1.0, 1.0, 0.0),
            class: Some(0),
        }],
    };
    assert!(build_targets(&[nan], &cfg, &dev).is_err());
    let nan_out = HeadOutputs {
        od: out.od.iter().map(|x| x.clone().div_scalar(0.0)).collect(),
        gd: out.gd.clone(),
    };
    let e = decode(&nan_out, &cfg, 0.0).unwrap_err().to_string();
    assert!(e.contains("NaN or infinite"), "{e}");
}
