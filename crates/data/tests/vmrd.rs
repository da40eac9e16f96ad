//! VMRD reader, checked reader and writer on fixtures written to SPEC section 3.

use image::Rgb;
use mtgrasp_data::image_io::{DepthImage, RgbImage, load_depth};
use mtgrasp_data::vmrd::{self, ImageSet};
use mtgrasp_data::{CheckOptions, DatasetFormat, Split, VMRD_CLASSES};

use mtgrasp_testutil::vmrd_fixture_copy as fixture_copy;

#[test]
fn loads_the_valid_fixture() {
    let dir = fixture_copy("vmrd", &[]);
    let report = vmrd::load_checked(dir.path()).unwrap();
    assert!(!report.has_errors(), "{:?}", report.problems);
    let ds = &report.dataset;
    assert_eq!(ds.format, DatasetFormat::Vmrd);
    assert_eq!(ds.classes.len(), 31);
    assert_eq!(ds.samples.len(), 3);

    let s1 = ds.sample("00001").unwrap();
    assert_eq!(s1.size, Some((64, 48)));
    assert_eq!(s1.objects.len(), 3);
    let boxx = s1.object(1).unwrap();
    assert_eq!(VMRD_CLASSES[boxx.class], "box");
    assert_eq!(
        (boxx.bbox.xmin, boxx.bbox.ymax),
        (4.0, 45.0),
        "1-based on disk, 0-based here"
    );
    assert_eq!(boxx.children, vec![2]);
    assert_eq!(s1.object(2).unwrap().parents, vec![1]);
    assert!(s1.object(3).unwrap().difficult);
    assert_eq!(
        s1.grasps.len(),
        4,
        "trailing class names and extra columns ignored"
    );
    assert_eq!(s1.grasps[1].corners[0].x, 30.5);
    assert!(s1.grasps.iter().all(|g| g.positive));
    assert_eq!(s1.depth_path, None);

    let s2 = ds.sample("00002").unwrap();
    assert_eq!(VMRD_CLASSES[s2.object(2).unwrap().class], "mobile phone");
    assert_eq!(s2.grasps.len(), 2);
    assert_eq!(report.dropped.positive, 1);
    let d = load_depth(s2.depth_path.as_ref().unwrap()).unwrap();
    assert!((d.get(10, 0).unwrap() - 0.61).abs() < 1e-6);
    assert_eq!(ds.sample("00003").unwrap().grasps[0].object, Some(1));

    assert_eq!(report.image_sets["trainval"], ["00001", "00002"]);
    assert_eq!(vmrd::read_image_set(dir.path(), "test").unwrap(), ["00003"]);
    let split = Split::from_image_sets(
        vmrd::read_image_set(dir.path(), "trainval").unwrap(),
        vmrd::read_image_set(dir.path(), "test").unwrap(),
    )
    .unwrap();
    assert_eq!(split.test_ids(1).unwrap(), ["00003"]);

    let check = mtgrasp_data::check(dir.path(), None, &CheckOptions::default()).unwrap();
    assert!(!check.is_broken(), "{:?}", check.problems);
    let s = &check.summary;
    assert_eq!(
        (s.samples, s.objects, s.positives, s.negatives),
        (3, 6, 7, 0)
    );
    assert_eq!(
        (
            s.parent_links,
            s.child_links,
            s.related_pairs,
            s.images_with_relations
        ),
        (2, 2, 2, 2)
    );
    assert_eq!(s.images_with_depth, 1);
    let table = s.table();
    assert!(table.contains("rectangles kept / dropped (NaN)"), "{table}");
    assert!(table.contains("mobile phone"), "{table}");
}

#[test]
fn broken_fixture_lists_every_error() {
    let dir = fixture_copy("vmrd-broken", &["00016"]);
    let report = vmrd::load_checked(dir.path()).unwrap();
    let errors: Vec<String> = report.errors().map(|p| p.error.to_string()).collect();
    let expect = [
        ("00010.xml:7: malformed XML", "unclosed <bndbox>"),
        ("00011.xml:5: unknown class \"spoon\"", "unknown class"),
        ("00012.txt:2: truncated grasp line", "truncated grasp line"),
        ("00013.txt:1: bad number \"4O\"", "bad number"),
        (
            "00014.txt:2: grasp for object index 7",
            "unknown object index",
        ),
        (
            "00015.xml:8: object 1 lists 9 in <father>",
            "relation to a missing id",
        ),
        ("00016.jpg: missing image", "missing image"),
        (
            "test.txt:1: id 00099 has no annotation",
            "image set id without annotation",
        ),
    ];
    assert_eq!(errors.len(), expect.len(), "{errors:#?}");
    for ((want, what), got) in expect.iter().zip(&errors) {
        assert!(got.contains(want), "{what}: expected {want:?} in {got:?}");
    }
    assert_eq!(report.dataset.samples.len(), 1, "only 00001 is fine");
    assert_eq!(report.samples_skipped, 7);
    let first = vmrd::load(dir.path()).unwrap_err();
    assert!(first.path.ends_with("00010.xml"));
}

#[test]
fn writer_round_trips_the_fixture() {
    let src = fixture_copy("vmrd", &[]);
    let ds = vmrd::load(src.path()).unwrap();
    let out = tempfile::tempdir().unwrap();
    let sets = [
        ImageSet::new("trainval", ["00001", "00002"]),
        ImageSet::new("test", ["00003"]),
    ];
    vmrd::write_dataset(out.path(), &ds, &sets).unwrap();
    let back = vmrd::load(out.path()).unwrap();
    assert_eq!(back.samples.len(), ds.samples.len());
    for (a, b) in ds.samples.iter().zip(&back.samples) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.size, b.size);
        assert_eq!(a.objects, b.objects);
        assert_eq!(a.grasps, b.grasps);
        assert_eq!(a.depth_path.is_some(), b.depth_path.is_some());
        assert_eq!(
            std::fs::read(&a.image_path).unwrap(),
            std::fs::read(&b.image_path).unwrap()
        );
    }
    assert_eq!(vmrd::read_image_set(out.path(), "test").unwrap(), ["00003"]);
    // writing again over itself is fine (images already in place)
    vmrd::write_dataset(out.path(), &back, &sets).unwrap();
    // an image set naming an unknown sample is refused before anything is written
    let other = tempfile::tempdir().unwrap();
    let e =
        vmrd::write_dataset(other.path(), &ds, &[ImageSet::new("test", ["00042"])]).unwrap_err();
    assert!(e.message.contains("00042"));
    assert!(!other.path().join("Annotations").exists());
}

#[test]
fn per_sample_writer_with_images() {
    let src = fixture_copy("vmrd", &[]);
    let ds = vmrd::load(src.path()).unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut s = ds.samples[1].clone();
    let rgb = RgbImage::from_pixel(64, 48, Rgb([1, 2, 3]));
    let depth = DepthImage::filled(64, 48, 1.25);
    let (img, d) = vmrd::write_images(out.path(), &s.id, &rgb, Some(&depth)).unwrap();
    s.image_path = img;
    s.depth_path = d;
    vmrd::write_sample(out.path(), &s, &ds.classes).unwrap();
    let report = vmrd::load_checked(out.path()).unwrap();
    assert!(!report.has_errors(), "{:?}", report.problems);
    let back = &report.dataset.samples[0];
    assert_eq!(back.objects, s.objects);
    assert_eq!(
        load_depth(back.depth_path.as_ref().unwrap()).unwrap(),
        depth
    );
    // a negative grasp cannot be written in VMRD
    let mut neg = s.clone();
    neg.grasps[0].positive = false;
    let e = vmrd::write_sample(out.path(), &neg, &ds.classes).unwrap_err();
    assert!(e.message.contains("negative"));
    // a grasp for an object that is not there
    let mut orphan = s.clone();
    orphan.grasps[0].object = Some(9);
    assert!(vmrd::write_sample(out.path(), &orphan, &ds.classes).is_err());
}

/// `data check` catches what the loaders let through: a truncated JPEG, a relation cycle,
/// an id in both image sets, an empty depth file and absurd coordinates.
#[test]
fn check_reports_truncated_images_cycles_shared_ids_empty_depth_and_absurd_coordinates() {
    let dir = fixture_copy("vmrd", &[]);
    let root = dir.path();
    let clean = mtgrasp_data::check::check(root, None, &CheckOptions::default()).unwrap();
    assert!(!clean.is_broken(), "{:?}", clean.problems);
    // 00001: the box also lies on the apple that lies on it.
    let xml_path = root.join("Annotations/00001.xml");
    let xml = std::fs::read_to_string(&xml_path).unwrap();
    let xml = xml.replacen("<father/>", "<father><num>2</num></father>", 1);
    let xml = xml.replacen("<children/>", "<children><num>1</num></children>", 1);
    std::fs::write(&xml_path, xml).unwrap();
    // 00002's JPEG cut in half; 00002's depth emptied.
    let jpg = root.join("JPEGImages/00002.jpg");
    let bytes = std::fs::read(&jpg).unwrap();
    std::fs::write(&jpg, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(root.join("Depth/00002.png"), b"").unwrap();
    // 00003 in both sets, and a grasp a kilometre away.
    std::fs::write(
        root.join("ImageSets/Main/trainval.txt"),
        "00001\n00002\n00003\n",
    )
    .unwrap();
    let grasps = root.join("Grasps/00003.txt");
    let mut g = std::fs::read_to_string(&grasps).unwrap();
    let obj = g
        .lines()
        .next()
        .unwrap()
        .split_whitespace()
        .nth(8)
        .unwrap()
        .to_string();
    g.push_str(&format!("1e6 1e6 1e6 2e6 2e6 2e6 2e6 1e6 {obj}\n"));
    std::fs::write(&grasps, g).unwrap();
    let t = std::time::Instant::now();
    let report = mtgrasp_data::check::check(root, None, &CheckOptions::default()).unwrap();
    assert!(t.elapsed().as_secs_f64() < 5.0);
    let errors: Vec<String> = report.errors().map(|p| p.to_string()).collect();
    let has = |what: &str| errors.iter().any(|e| e.contains(what));
    assert!(has("cycle"), "{errors:?}");
    assert!(has("truncated JPEG"), "{errors:?}");
    assert!(has("empty depth file"), "{errors:?}");
    assert!(has("in both trainval and test"), "{errors:?}");
    assert!(has("image sizes outside"), "{errors:?}");
}
