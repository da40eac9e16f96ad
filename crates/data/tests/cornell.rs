//! Cornell reader on real files (fixtures copied from the real Cornell sample), a hand-made
//! point cloud, the writer, and the full real sample through `MTGRASP_DATA`.

use image::Rgb;
use mtgrasp_data::image_io::{DepthImage, RgbImage, load_depth, save_depth_tiff, save_rgb};
use mtgrasp_data::{CheckOptions, DatasetFormat, GraspAnn, Sample, Severity, Split, cornell};
use mtgrasp_geometry::Point;
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    mtgrasp_testutil::fixture("cornell")
}

/// The fixture folder copied to a temporary one, with generated images for the samples
/// that have none and a tiny depth TIFF for pcd0165.
fn fixture_copy() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for e in std::fs::read_dir(fixtures()).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dir.path().join(p.file_name().unwrap())).unwrap();
    }
    let img = RgbImage::from_pixel(640, 480, Rgb([90, 120, 150]));
    save_rgb(&dir.path().join("pcd0154r.png"), &img).unwrap();
    save_rgb(&dir.path().join("pcd0165r.png"), &img).unwrap();
    std::fs::write(
        dir.path().join("objects.tsv"),
        "image\tobject\tname\r\npcd0154\t15\twire-glasses\r\npcd0165\t18\thair-brush\r\npcd0177\t21\ttoothbrush-b\r\n",
    )
    .unwrap();
    dir
}

#[test]
fn loads_real_rectangle_files() {
    let dir = fixture_copy();
    // a tiny depth image of the wrong size: loading does not decode it, check does
    save_depth_tiff(
        &dir.path().join("pcd0165d.tiff"),
        &DepthImage::filled(4, 3, 0.7),
    )
    .unwrap();
    let report = cornell::load_checked(dir.path()).unwrap();
    assert!(!report.has_errors(), "{:?}", report.problems);
    let ds = &report.dataset;
    assert_eq!(ds.format, DatasetFormat::Cornell);
    let ids: Vec<&str> = ds.samples.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids, ["pcd0154", "pcd0165", "pcd0177"]);

    let s165 = ds.sample("pcd0165").unwrap();
    assert_eq!(
        s165.positive_grasps().count(),
        2,
        "the NaN rectangle is dropped"
    );
    assert_eq!(s165.grasps.len(), 5);
    assert_eq!(s165.grasps[0].corners[0], Point::new(310.0, 269.716));
    assert_eq!(report.dropped.positive, 1);
    assert_eq!(report.dropped.negative, 0);
    let nan_warning = report
        .warnings()
        .find(|p| p.error.path.ends_with("pcd0165cpos.txt"))
        .unwrap();
    assert_eq!(nan_warning.error.line, Some(9));
    assert_eq!(s165.object_key.as_deref(), Some("18"));
    assert_eq!(report.object_names["18"], "hair-brush");
    assert!(s165.depth_path.as_ref().unwrap().ends_with("pcd0165d.tiff"));

    let s154 = ds.sample("pcd0154").unwrap();
    assert!(s154.grasps.iter().all(|g| g.positive), "empty cneg file");
    assert_eq!(s154.depth_path, None);
    let s177 = ds.sample("pcd0177").unwrap();
    assert_eq!(s177.size, Some((640, 480)));
    assert!(s177.depth_path.as_ref().unwrap().ends_with("pcd0177.txt"));

    // the full check decodes images and finds the 4x3 depth
    let check = mtgrasp_data::check(dir.path(), None, &CheckOptions::default()).unwrap();
    assert!(check.is_broken());
    let e: Vec<_> = check.errors().collect();
    assert_eq!(e.len(), 1, "{e:?}");
    assert!(e[0].error.message.contains("depth is 4x3"));
    assert_eq!(check.summary.samples, 3);
    assert_eq!(check.summary.dropped.total(), 1);
    assert_eq!(check.summary.physical_objects.len(), 3);
}

#[test]
fn point_cloud_gives_ggcnn_depth() {
    let d = load_depth(&fixtures().join("pcd0177.txt")).unwrap();
    assert_eq!((d.width, d.height), (640, 480));
    assert_eq!(d.get(0, 0), Some(0.5));
    assert_eq!(d.get(1, 1), Some(1.0));
    assert_eq!(d.get(639, 479), Some(1.0));
    assert_eq!(d.get(100, 0), Some(1.0));
    let want = (1924.064f64.powi(2) + 647.111f64.powi(2) + 119.4176f64.powi(2)).sqrt() / 1000.0;
    assert!((f64::from(d.get(587, 39).unwrap()) - want).abs() < 1e-6);
    assert_eq!(d.hole_count(), 640 * 480 - 5);
    let filled = d.inpainted().unwrap();
    assert_eq!(filled.hole_count(), 0);
}

#[test]
fn errors_name_file_and_line() {
    let dir = fixture_copy();
    // truncated cpos, bad number in cneg, missing image
    let cpos = std::fs::read_to_string(dir.path().join("pcd0154cpos.txt")).unwrap();
    let lines: Vec<&str> = cpos.lines().collect();
    std::fs::write(
        dir.path().join("pcd0154cpos.txt"),
        lines[..lines.len() - 1].join("\r\n"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("pcd0165cneg.txt"),
        "1 2\r\n3 4\r\n5 six\r\n7 8\r\n",
    )
    .unwrap();
    std::fs::remove_file(dir.path().join("pcd0177r.png")).unwrap();
    let report = cornell::load_checked(dir.path()).unwrap();
    let errors: Vec<String> = report.errors().map(|p| p.error.to_string()).collect();
    assert_eq!(errors.len(), 3, "{errors:?}");
    assert!(
        errors[0].contains(&format!("pcd0154cpos.txt:{}: truncated", lines.len() - 1)),
        "{}",
        errors[0]
    );
    assert!(
        errors[1].contains("pcd0165cneg.txt:3: bad number \"six\""),
        "{}",
        errors[1]
    );
    assert!(
        errors[2].contains("pcd0177r.png: missing image"),
        "{}",
        errors[2]
    );
    assert_eq!(report.samples_skipped, 3);
    let first = cornell::load(dir.path()).unwrap_err();
    assert!(first.path.ends_with("pcd0154cpos.txt"));
    // a corrupt image header
    let dir = fixture_copy();
    std::fs::write(
        dir.path().join("pcd0154r.png"),
        b"\x89PNG\r\n\x1a\nnot really",
    )
    .unwrap();
    let e = cornell::load(dir.path()).unwrap_err();
    assert!(e.path.ends_with("pcd0154r.png"), "{e}");
}

#[test]
fn z_txt_in_processed_data_and_nested_folders() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("01");
    std::fs::create_dir_all(&sub).unwrap();
    std::fs::create_dir_all(dir.path().join("processedData")).unwrap();
    std::fs::write(
        dir.path().join("processedData/z.txt"),
        "154 15 glasses 0.1 0.2\n154 15 glasses 0.3 0.4\n165 18 brush\n",
    )
    .unwrap();
    for f in [
        "pcd0154cpos.txt",
        "pcd0154cneg.txt",
        "pcd0165cpos.txt",
        "pcd0165cneg.txt",
    ] {
        std::fs::copy(fixtures().join(f), sub.join(f)).unwrap();
    }
    let img = RgbImage::new(640, 480);
    save_rgb(&sub.join("pcd0154r.png"), &img).unwrap();
    save_rgb(&sub.join("pcd0165r.png"), &img).unwrap();
    assert_eq!(
        mtgrasp_data::detect_format(dir.path()).unwrap(),
        DatasetFormat::Cornell
    );
    let ds = mtgrasp_data::Dataset::load(dir.path()).unwrap();
    assert_eq!(ds.samples.len(), 2);
    assert_eq!(ds.samples[0].object_key.as_deref(), Some("15"));
    assert_eq!(ds.samples[1].object_key.as_deref(), Some("18"));
}

#[test]
fn writer_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let corners = |x: f64| {
        [
            Point::new(x, 1.5),
            Point::new(x + 10.0, 1.5),
            Point::new(x + 10.0, 4.25),
            Point::new(x, 4.25),
        ]
    };
    let sample = Sample {
        id: "pcd0042".into(),
        image_path: PathBuf::new(),
        depth_path: None,
        size: Some((32, 24)),
        objects: vec![],
        grasps: vec![
            GraspAnn {
                corners: corners(1.0),
                object: None,
                positive: true,
            },
            GraspAnn {
                corners: corners(2.0 / 3.0),
                object: None,
                positive: true,
            },
            GraspAnn {
                corners: corners(7.0),
                object: None,
                positive: false,
            },
        ],
        object_key: Some("3".into()),
    };
    let depth = DepthImage::filled(32, 24, 0.75);
    cornell::write_sample(
        dir.path(),
        &sample,
        Some(&RgbImage::new(32, 24)),
        Some(&depth),
    )
    .unwrap();
    cornell::write_objects_tsv(dir.path(), &[("pcd0042".into(), "3".into(), "mug".into())])
        .unwrap();
    let ds = cornell::load(dir.path()).unwrap();
    let back = &ds.samples[0];
    assert_eq!(back.grasps, sample.grasps);
    assert_eq!(back.object_key, sample.object_key);
    assert_eq!(back.size, Some((32, 24)));
    assert_eq!(
        load_depth(back.depth_path.as_ref().unwrap()).unwrap(),
        depth
    );
    assert!(
        cornell::write_sample(
            dir.path(),
            &Sample {
                id: "x/y".into(),
                ..sample
            },
            None,
            None
        )
        .is_err()
    );
}

/// The real 81-sample set in `$MTGRASP_DATA/cornell`.
#[test]
fn real_cornell_sample_loads() {
    let Some(root) = mtgrasp_testutil::real_data("cornell") else {
        return;
    };
    let report = cornell::load_checked(&root).unwrap();
    let errors: Vec<_> = report.errors().collect();
    assert!(errors.is_empty(), "{errors:?}");
    let ds = &report.dataset;
    assert_eq!(ds.samples.len(), 81);
    assert!(
        ds.samples
            .iter()
            .all(|s| s.object_key.is_some() && s.depth_path.is_some())
    );
    assert!(
        report.dropped.total() >= 1,
        "pcd0165cpos.txt has a NaN rectangle"
    );
    assert!(
        report
            .problems
            .iter()
            .all(|p| p.severity == Severity::Warning)
    );
    // depth: float32 480x640 in metres, about 0.03..2
    let d = load_depth(ds.samples[0].depth_path.as_ref().unwrap()).unwrap();
    assert_eq!((d.width, d.height), (640, 480));
    let (lo, hi) = d.reading_range().unwrap();
    assert!(lo > 0.0 && hi < 5.0, "{lo}..{hi}");
    // object-wise folds keep the 22 objects whole
    let split = Split::object_wise(&ds.samples, 5, 0).unwrap();
    for s in &ds.samples {
        let fold = split.fold_of(&s.id).unwrap();
        for t in ds.samples.iter().filter(|t| t.object_key == s.object_key) {
            assert_eq!(split.fold_of(&t.id), Some(fold));
        }
    }
}
