//! The input path on the real files in `$MTGRASP_DATA` (see `mtgrasp_testutil::real_data`):
//! Cornell RG-D crops with their labels, and VMRD photos of any size letterboxed and
//! mapped back.

use mtgrasp_data::image_io::{load_depth, load_rgb};
use mtgrasp_data::{Dataset, DatasetFormat};
use mtgrasp_geometry::Point;
use mtgrasp_model::*;
use std::path::PathBuf;

#[test]
fn cornell_samples_become_rgd_crops_with_their_grasps() {
    let Some(cornell) = mtgrasp_testutil::real_data("cornell") else {
        return;
    };
    let ds = Dataset::load_as(cornell, DatasetFormat::Cornell).unwrap();
    let mut cfg = ModelConfig::cornell_paper();
    cfg.backbone.width_multiplier = 0.125;
    let dev = Device::flex();
    let net = MultiTaskNet::new(&cfg, &dev).unwrap();
    for sample in ds.samples.iter().take(3) {
        let rgb = load_rgb(&sample.image_path).unwrap();
        let depth = load_depth(sample.depth_path.as_ref().expect("the sample has depth")).unwrap();
        let positives: Vec<_> = sample
            .positive_grasps()
            .filter_map(|g| g.rect().ok())
            .collect();
        let (w, h) = rgb.dimensions();
        let t = InputTransform::for_labelled_image(w, h, &positives, &cfg);
        assert!((t.scale - 320.0 / 360.0).abs() < 1e-12);
        let chw = prepare_chw(&rgb, Some(&depth), &t, &cfg).unwrap();
        assert_eq!(chw.len(), 3 * 320 * 320);
        assert!(chw.iter().all(|v| v.is_finite()));
        let d = &chw[2 * 320 * 320..];
        // GG-CNN's normalisation: centred on the median, the table's slope unsaturated
        let mut q = d.to_vec();
        q.sort_by(f32::total_cmp);
        let quantile = |p: usize| q[p * (q.len() - 1) / 100];
        assert!(
            quantile(50).abs() < 0.05,
            "{}: median {}",
            sample.id,
            quantile(50)
        );
        assert!(
            quantile(1) > -1.0 && quantile(99) < 1.0,
            "{}: saturated",
            sample.id
        );
        assert!(
            quantile(90) - quantile(10) > 0.05,
            "{}: flat depth",
            sample.id
        );
        let labels = Labels::from_sample(sample, &t, &cfg).unwrap();
        assert_eq!(
            labels.grasps.len(),
            positives.len(),
            "{}: the crop holds every grasp",
            sample.id
        );
        let targets = build_targets(&[labels], &cfg, &dev).unwrap();
        assert!(!targets.assignments.is_empty());
        let x = stack_inputs(&[chw], &cfg, &dev).unwrap();
        let out = net.forward(x).unwrap();
        let terms = loss(&out, &targets, &LossConfig::default()).unwrap();
        assert!(terms.values.total.is_finite());
    }
}

#[test]
fn vmrd_photos_of_any_size_are_letterboxed_and_mapped_back() {
    let Some(photos_dir) = mtgrasp_testutil::real_data("vmrd-photos") else {
        return;
    };
    let mut photos: Vec<PathBuf> = std::fs::read_dir(photos_dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    photos.sort();
    assert!(!photos.is_empty());
    let cfg = ModelConfig::tiny_vmrd(128, &mtgrasp_data::VMRD_CLASSES);
    let dev = Device::flex();
    let net = MultiTaskNet::new(&cfg, &dev).unwrap();
    for p in photos.iter().take(2) {
        let rgb = load_rgb(p).unwrap();
        let (w, h) = rgb.dimensions();
        let (x, t) = prepare_input(&rgb, None, &cfg, &dev).unwrap();
        assert_eq!(x.dims(), [1, 3, 128, 128]);
        let dets = decode(&net.forward(x).unwrap(), &cfg, 0.0)
            .unwrap()
            .remove(0);
        let img = dets.to_image(&t);
        // the network input covers the whole image, tight along its longer side
        let lo = t.to_image(Point::new(0.0, 0.0));
        let hi = t.to_image(Point::new(128.0, 128.0));
        let (w, h) = (w as f64, h as f64);
        assert!(lo.x <= 1e-9 && lo.y <= 1e-9 && hi.x >= w - 1e-9 && hi.y >= h - 1e-9);
        let tight_x = lo.x.abs() < 1e-9 && (hi.x - w).abs() < 1e-9;
        let tight_y = lo.y.abs() < 1e-9 && (hi.y - h).abs() < 1e-9;
        assert!(tight_x || tight_y);
        // every anchor decodes (min_score 0), its centre inside the network input
        assert_eq!(img.objects.len(), 3 * (4 * 4 + 8 * 8 + 16 * 16));
        for o in &img.objects {
            let c = o.bbox.centre();
            assert!(
                c.x >= lo.x && c.x <= hi.x && c.y >= lo.y && c.y <= hi.y,
                "{c:?}"
            );
        }
    }
}

/// On the real Cornell sample, the crop centred on the object found above the table
/// (what `predict` uses, knowing no labels) lands where the crop centred on the labelled
/// grasps (what training and `train-cv` use) lands, and holds the labelled grasps.
#[test]
fn cornell_foreground_crop_agrees_with_the_labelled_crop() {
    let Some(cornell) = mtgrasp_testutil::real_data("cornell") else {
        return;
    };
    let ds = Dataset::load_as(cornell, DatasetFormat::Cornell).unwrap();
    let cfg = ModelConfig::cornell_paper();
    let mut offsets = Vec::new();
    let mut offsets_centred = Vec::new();
    let mut grasps_inside = (0usize, 0usize);
    let mut inside_centred = 0usize;
    for sample in &ds.samples {
        let rgb = load_rgb(&sample.image_path).unwrap();
        let depth = load_depth(sample.depth_path.as_ref().unwrap()).unwrap();
        let positives: Vec<_> = sample
            .positive_grasps()
            .filter_map(|g| g.rect().ok())
            .collect();
        let (w, h) = rgb.dimensions();
        let labelled = InputTransform::for_labelled_image(w, h, &positives, &cfg);
        let found = InputTransform::for_frame(&rgb, Some(&depth), &cfg);
        let origin = |t: &InputTransform| t.to_image(Point::new(0.0, 0.0));
        let (a, b) = (origin(&labelled), origin(&found));
        offsets.push(((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt());
        let c = origin(&InputTransform::for_image(w, h, &cfg));
        offsets_centred.push(((a.x - c.x).powi(2) + (a.y - c.y).powi(2)).sqrt());
        let centred = InputTransform::for_image(w, h, &cfg);
        let inside = |t: &InputTransform, g: &mtgrasp_geometry::GraspRect| {
            let p = t.to_net(Point::new(g.cx, g.cy));
            (0.0..320.0).contains(&p.x) && (0.0..320.0).contains(&p.y)
        };
        for g in &positives {
            grasps_inside.1 += 1;
            grasps_inside.0 += usize::from(inside(&found, g));
            inside_centred += usize::from(inside(&centred, g));
        }
    }
    offsets.sort_by(f64::total_cmp);
    offsets_centred.sort_by(f64::total_cmp);
    let n = offsets.len();
    let median = offsets[n / 2];
    let p90 = offsets[(n * 9) / 10];
    let within_30 = offsets.iter().filter(|d| **d <= 30.0).count();
    eprintln!(
        "{n} images: crop offset from the labelled crop median {median:.1} px, 90th percentile \
         {p90:.1} px, max {:.1} px, {within_30} within 30 px; {} of {} positive grasp centres \
         inside the found crop; the image-centred crop: median offset {:.1} px, 90th \
         percentile {:.1} px, {inside_centred} grasp centres inside",
        offsets[n - 1],
        grasps_inside.0,
        grasps_inside.1,
        offsets_centred[n / 2],
        offsets_centred[(n * 9) / 10],
    );
    assert!(median <= 20.0, "median offset {median}");
    assert!(within_30 * 10 >= n * 8, "{within_30} of {n} within 30 px");
    assert!(grasps_inside.0 * 100 >= grasps_inside.1 * 98);
}
