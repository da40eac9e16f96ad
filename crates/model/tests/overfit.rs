//! The proof that loss, targets and decode agree: a tiny network trained on 4 synthetic
//! images drives its loss down at least 10x and then, decoded and post-processed, gives
//! its ground truth back — mAPg 1.0 (VMRD-like, multi-task) and Cornell accuracy 4/4
//! (GD-only, RG-D).

use burn::optim::{AdamConfig, GradientsParams};
use image::{Rgb, RgbImage};
use mtgrasp_data::{Dataset, DatasetFormat, DepthImage, GraspAnn, ObjectAnn, Sample};
use mtgrasp_eval::{CornellOptions, VmrdOptions, evaluate_cornell, evaluate_vmrd};
use mtgrasp_geometry::{BBox, GraspRect};
use mtgrasp_model::*;
use mtgrasp_scene::{PostprocessConfig, postprocess};
use std::f64::consts::FRAC_PI_2;
use std::time::Instant;

const SIZE: usize = 96;
const CLASSES: [&str; 3] = ["box", "banana", "apple"];
const COLOURS: [[u8; 3]; 3] = [[200, 40, 40], [230, 200, 30], [40, 170, 60]];

/// One synthetic image: coloured rectangles (objects) on a grey table, an optional depth
/// map (objects 4 cm above the table), and its labels.
struct Synthetic {
    sample: Sample,
    rgb: RgbImage,
    depth: DepthImage,
}

fn fill(img: &mut RgbImage, depth: &mut DepthImage, b: &BBox, colour: [u8; 3], z: f32) {
    for y in b.ymin as u32..b.ymax as u32 {
        for x in b.xmin as u32..b.xmax as u32 {
            // a little texture so that the colour is not the only cue
            let t = ((x * 7 + y * 13) % 11) as u8;
            img.put_pixel(x, y, Rgb(colour.map(|c| c.saturating_sub(t))));
            depth.data[(y * depth.width + x) as usize] = z;
        }
    }
}

/// `objects`: (class, box, index of the object it lies on), drawn in order; each gets a
/// grasp across its shorter side at its centre.
fn synthetic(
    id: &str,
    objects: &[(usize, [f64; 4], Option<u32>)],
    with_objects: bool,
) -> Synthetic {
    let n = SIZE as u32;
    let mut rgb = RgbImage::from_pixel(n, n, Rgb([128, 128, 128]));
    let mut depth = DepthImage {
        width: n,
        height: n,
        data: vec![0.6; (n * n) as usize],
    };
    let mut anns = Vec::new();
    let mut grasps = Vec::new();
    for (i, &(class, b, under)) in objects.iter().enumerate() {
        let bbox = BBox::new(b[0], b[1], b[2], b[3]);
        let z = 0.56 - 0.03 * under.map_or(0.0, |_| 1.0);
        fill(&mut rgb, &mut depth, &bbox, COLOURS[class], z);
        let index = i as u32 + 1;
        let (w, h) = (bbox.width(), bbox.height());
        let c = bbox.centre();
        // opening across the short side, jaw a third of the long side
        let rect = if w >= h {
            GraspRect::new(c.x, c.y, h * 1.2, w / 3.0, FRAC_PI_2)
        } else {
            GraspRect::new(c.x, c.y, w * 1.2, h / 3.0, 0.0)
        };
        grasps.push(GraspAnn {
            corners: rect.corners(),
            object: with_objects.then_some(index),
            positive: true,
        });
        anns.push(ObjectAnn {
            index,
            class,
            bbox,
            difficult: false,
            parents: under.into_iter().collect(),
            children: Vec::new(),
        });
    }
    for i in 0..anns.len() {
        let parents = anns[i].parents.clone();
        for p in parents {
            let child = anns[i].index;
            if let Some(o) = anns.iter_mut().find(|o| o.index == p) {
                o.children.push(child);
            }
        }
    }
    Synthetic {
        sample: Sample {
            id: id.to_string(),
            image_path: format!("{id}.png").into(),
            depth_path: None,
            size: Some((n, n)),
            objects: if with_objects { anns } else { Vec::new() },
            grasps,
            object_key: None,
        },
        rgb,
        depth,
    }
}

/// Trains `cfg` on the images with Adam and returns the network (validation mode) and
/// the first and last loss.
fn overfit(cfg: &ModelConfig, data: &[Synthetic], steps: usize) -> (MultiTaskNet, f32, f32) {
    let dev = Device::flex().autodiff();
    dev.seed(17);
    let t = InputTransform::letterbox(SIZE as u32, SIZE as u32, SIZE);
    let chw: Vec<Vec<f32>> = data
        .iter()
        .map(|s| prepare_chw(&s.rgb, Some(&s.depth), &t, cfg).unwrap())
        .collect();
    let labels: Vec<Labels> = data
        .iter()
        .map(|s| Labels::from_sample(&s.sample, &t, cfg).unwrap())
        .collect();
    let x = stack_inputs(&chw, cfg, &dev).unwrap();
    let targets = build_targets(&labels, cfg, &dev).unwrap();
    assert_eq!(targets.dropped, 0);
    let lc = LossConfig::default();
    let mut net = MultiTaskNet::new(cfg, &dev).unwrap();
    let mut opt = AdamConfig::new().init();
    let (mut first, mut last) = (f32::NAN, f32::NAN);
    let start = Instant::now();
    for step in 0..steps {
        let out = net.forward(x.clone()).unwrap();
        let terms = loss(&out, &targets, &lc).unwrap();
        if step == 0 {
            first = terms.values.total;
            eprintln!("step 0: {:?}", terms.values);
        }
        last = terms.values.total;
        if step % 50 == 0 {
            eprintln!(
                "step {step}: loss {last:.4} ({:.1} s)",
                start.elapsed().as_secs_f64()
            );
        }
        let grads = GradientsParams::from_grads(terms.total.backward(), &net);
        // a short decay at the end lets the batch-norm running statistics settle
        let lr = if step < steps * 3 / 4 { 2e-3 } else { 2e-4 };
        net = opt.step(lr, net, grads);
    }
    eprintln!(
        "final loss {last:.4} after {steps} steps, {:.1} s",
        start.elapsed().as_secs_f64()
    );
    (net.valid(), first, last)
}

fn predict(net: &MultiTaskNet, data: &[Synthetic]) -> Vec<mtgrasp_scene::PredictionRecord> {
    let cfg = net.config().clone();
    let dev = Device::flex();
    data.iter()
        .map(|s| {
            let (x, t) = prepare_input(&s.rgb, Some(&s.depth), &cfg, &dev).unwrap();
            let out = net.forward(x).unwrap();
            let dets = decode(&out, &cfg, 0.005).unwrap().remove(0).to_image(&t);
            let scene = postprocess(
                &dets.objects,
                &dets.grasps,
                &cfg.classes,
                &PostprocessConfig::default(),
            )
            .unwrap();
            scene.to_record(&s.sample.id)
        })
        .collect()
}

#[test]
fn tiny_multitask_network_overfits_four_images() {
    let data = vec![
        synthetic(
            "00001",
            &[
                (0, [8.0, 12.0, 60.0, 70.0], None),
                (2, [24.0, 28.0, 48.0, 52.0], Some(1)),
            ],
            true,
        ),
        synthetic(
            "00002",
            &[
                (1, [50.0, 16.0, 90.0, 40.0], None),
                (0, [10.0, 56.0, 42.0, 88.0], None),
            ],
            true,
        ),
        synthetic(
            "00003",
            &[
                (1, [14.0, 20.0, 80.0, 44.0], None),
                (2, [56.0, 58.0, 84.0, 86.0], None),
            ],
            true,
        ),
        synthetic(
            "00004",
            &[
                (2, [10.0, 10.0, 34.0, 34.0], None),
                (0, [40.0, 44.0, 88.0, 80.0], None),
            ],
            true,
        ),
    ];
    let mut cfg = ModelConfig::tiny_vmrd(SIZE, &CLASSES);
    cfg.input.mode = InputMode::Rgbd;
    let (net, first, last) = overfit(&cfg, &data, 160);
    assert!(last < first / 10.0, "loss {first} -> {last}");
    let records = predict(&net, &data);
    let dataset = Dataset {
        format: DatasetFormat::Vmrd,
        root: ".".into(),
        classes: CLASSES.iter().map(|s| s.to_string()).collect(),
        samples: data.iter().map(|s| s.sample.clone()).collect(),
    };
    let report = evaluate_vmrd(&dataset, &records, &VmrdOptions::default(), None).unwrap();
    for c in &report.per_class {
        eprintln!("{c:?}");
    }
    assert_eq!(report.map_g, Some(1.0), "{records:#?}");
    // the relation learned from CC: the apple lies on the box in image 1
    let r = &records[0];
    let apple = r.objects.iter().position(|o| o.class == "apple").unwrap();
    let boxx = r.objects.iter().position(|o| o.class == "box").unwrap();
    assert!(
        r.relations
            .iter()
            .any(|x| x.parent == boxx && x.child == apple),
        "{:?}",
        r.relations
    );
}

#[test]
fn tiny_gd_only_network_overfits_four_images() {
    let data = vec![
        synthetic("pcd0100", &[(0, [20.0, 40.0, 76.0, 58.0], None)], false),
        synthetic("pcd0101", &[(1, [40.0, 10.0, 58.0, 80.0], None)], false),
        synthetic("pcd0102", &[(2, [30.0, 30.0, 66.0, 60.0], None)], false),
        synthetic("pcd0103", &[(0, [10.0, 60.0, 50.0, 86.0], None)], false),
    ];
    let cfg = ModelConfig::tiny_cornell(SIZE, InputMode::Rgd);
    let (net, first, last) = overfit(&cfg, &data, 100);
    assert!(last < first / 10.0, "loss {first} -> {last}");
    let records = predict(&net, &data);
    let dataset = Dataset {
        format: DatasetFormat::Cornell,
        root: ".".into(),
        classes: Vec::new(),
        samples: data.iter().map(|s| s.sample.clone()).collect(),
    };
    let report = evaluate_cornell(&dataset, &records, &CornellOptions::default(), None).unwrap();
    assert_eq!(report.correct, 4, "{:#?}", report.per_image);
}
