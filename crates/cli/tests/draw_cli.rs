//! End-to-end tests of `mtgrasp draw` and `mtgrasp data show`: the pictures are checked
//! pixel by pixel where the convention puts colours (opening edges red, jaw edges blue).

mod util;
use util::mtgrasp;

use mtgrasp_data::image_io::{RgbImage, load_rgb, save_rgb};
use predicates::prelude::*;
use std::path::Path;

const RED: [u8; 3] = [255, 0, 0];
const BLUE: [u8; 3] = [0, 0, 255];

fn grey(w: u32, h: u32) -> RgbImage {
    RgbImage::from_raw(w, h, vec![128; (w * h * 3) as usize]).unwrap()
}

fn pixel(img: &RgbImage, x: u32, y: u32) -> [u8; 3] {
    img.get_pixel(x, y).0
}

/// Corners (60, 85) (140, 85) (140, 115) (60, 115): opening edges horizontal.
const RECORDS: &str = r#"{"image": "00001", "grasps": [{"corners": [[60,85],[140,85],[140,115],[60,115]], "score": 0.9, "class": "cup"}], "objects": [{"bbox": [20, 20, 180, 180], "class": "cup", "score": 0.88, "grasp": {"corners": [[60,85],[140,85],[140,115],[60,115]], "score": 0.9}, "children": [], "parents": []}], "relations": []}
{"image": "pcd0100", "grasps": [{"corners": [[85,60],[85,140],[115,140],[115,60]], "score": 0.7}]}
{"image": "00003", "objects": []}
"#;

#[test]
fn draws_every_record_and_reports_the_missing_image() {
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("data");
    std::fs::create_dir_all(images.join("JPEGImages")).unwrap();
    save_rgb(&images.join("JPEGImages/00001.jpg"), &grey(200, 200)).unwrap();
    save_rgb(&images.join("pcd0100r.png"), &grey(200, 200)).unwrap();
    let pred = dir.path().join("p.jsonl");
    std::fs::write(&pred, RECORDS).unwrap();
    let out = dir.path().join("out");
    mtgrasp()
        .args(["draw", "--pred"])
        .arg(&pred)
        .arg("--images")
        .arg(&images)
        .arg("--out")
        .arg(&out)
        .assert()
        .failure()
        .stderr(predicate::str::contains("no image for \"00003\""))
        .stderr(predicate::str::contains(
            "1 of 3 records could not be drawn",
        ));
    // The other two were drawn.
    let vmrd = load_rgb(&out.join("00001.png")).unwrap();
    assert_eq!(pixel(&vmrd, 100, 85), RED);
    assert_eq!(pixel(&vmrd, 100, 115), RED);
    assert_eq!(pixel(&vmrd, 140, 100), BLUE);
    assert_eq!(pixel(&vmrd, 60, 100), BLUE);
    // Cornell: the opening runs down the image (p0 -> p1 vertical).
    let cornell = load_rgb(&out.join("pcd0100.png")).unwrap();
    assert_eq!(pixel(&cornell, 85, 100), RED);
    assert_eq!(pixel(&cornell, 100, 140), BLUE);
    assert!(!out.join("00003.png").exists());
    // No temporary files left behind; the folder's list of what draw wrote there
    // (mtgrasp_data::outputs) names the pictures.
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [".mtgrasp-outputs", "00001.png", "pcd0100.png"],
        "{names:?}"
    );
}

#[test]
fn draw_with_a_target_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let images = dir.path().join("JPEGImages");
    std::fs::create_dir_all(&images).unwrap();
    save_rgb(&images.join("00001.jpg"), &grey(200, 200)).unwrap();
    let pred = dir.path().join("p.jsonl");
    std::fs::write(&pred, RECORDS.lines().next().unwrap()).unwrap();
    let out = dir.path().join("out");
    // The image folder itself is accepted too.
    mtgrasp()
        .args(["draw", "--target", "cup", "--pred"])
        .arg(&pred)
        .arg("--images")
        .arg(&images)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let img = load_rgb(&out.join("00001.png")).unwrap();
    // The pick-order badge "1": a white disc at the left end of the label, which sits
    // 14.4 px high above the box (disc centre (27.2, 12.8)).
    let whites = (19..36)
        .flat_map(|x| (5..21).map(move |y| (x, y)))
        .filter(|&(x, y)| pixel(&img, x, y) == [255, 255, 255])
        .count();
    assert!(whites > 40, "{whites}");
    // An unknown target class is refused as on plan and predict, before any drawing.
    mtgrasp()
        .args(["draw", "--target", "spaceship", "--pred"])
        .arg(&pred)
        .arg("--images")
        .arg(&images)
        .arg("--out")
        .arg(dir.path().join("out2"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("unknown target class"));
    assert!(!dir.path().join("out2").exists());
    // `mtgrasp draw` of `pred` from `images` into `out`, expected to fail with `message`.
    let fails = |images: &Path, out: &Path, message: &str| {
        mtgrasp()
            .args(["draw", "--pred"])
            .arg(&pred)
            .arg("--images")
            .arg(images)
            .arg("--out")
            .arg(out)
            .assert()
            .failure()
            .stderr(predicate::str::contains(message.to_string()));
    };
    // A corrupt image is an error naming it.
    std::fs::write(images.join("00001.jpg"), b"not a jpeg").unwrap();
    fails(&images, &out, "00001.jpg");
    fails(&dir.path().join("nope"), &out, "not a folder");
    // The pictures never go into the image folder (nor its data set's), nor onto a file.
    fails(&images, &images, "--out is the image folder");
    fails(dir.path(), &images, "--out is the image folder");
    fails(&images, &pred, "--out must be a folder");
    assert_eq!(
        std::fs::read_to_string(&pred).unwrap(),
        RECORDS.lines().next().unwrap()
    );
}

/// A VMRD-format set with one 200x200 image: a box (index 1) under an apple (index 2),
/// one grasp on the box with its opening edges horizontal.
fn write_vmrd(root: &Path) {
    for d in ["Annotations", "Grasps", "JPEGImages", "ImageSets/Main"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    let xml = r#"<annotation>
  <filename>00001.jpg</filename>
  <size><width>200</width><height>200</height><depth>3</depth></size>
  <object><name>box</name><difficult>0</difficult>
    <bndbox><xmin>21</xmin><ymin>21</ymin><xmax>181</xmax><ymax>181</ymax></bndbox>
    <index>1</index><father/><children><num>2</num></children></object>
  <object><name>apple</name><difficult>0</difficult>
    <bndbox><xmin>151</xmin><ymin>151</ymin><xmax>200</xmax><ymax>200</ymax></bndbox>
    <index>2</index><father><num>1</num></father><children/></object>
</annotation>
"#;
    std::fs::write(root.join("Annotations/00001.xml"), xml).unwrap();
    std::fs::write(
        root.join("Grasps/00001.txt"),
        "60 85 140 85 140 115 60 115 1\n",
    )
    .unwrap();
    std::fs::write(root.join("ImageSets/Main/trainval.txt"), "00001\n").unwrap();
    std::fs::write(root.join("ImageSets/Main/test.txt"), "").unwrap();
    save_rgb(&root.join("JPEGImages/00001.jpg"), &grey(200, 200)).unwrap();
}

#[test]
fn data_show_draws_a_vmrd_sample() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("vmrd");
    write_vmrd(&root);
    let out = dir.path().join("show/00001.png");
    mtgrasp()
        .args(["data", "show"])
        .arg(&root)
        .args(["--sample", "00001", "--out"])
        .arg(&out)
        .assert()
        .success();
    let img = load_rgb(&out).unwrap();
    // --out naming a label file (or anything but a .png) is refused, the file untouched.
    let label = root.join("Grasps/00001.txt");
    let before = std::fs::read(&label).unwrap();
    mtgrasp()
        .args(["data", "show"])
        .arg(&root)
        .args(["--sample", "00001", "--out"])
        .arg(&label)
        .assert()
        .failure()
        .stderr(predicate::str::contains("--out must name a .png file"));
    assert_eq!(std::fs::read(&label).unwrap(), before);
    // The grasp's opening edge (row 85, give or take the 1-based conversion) is red and
    // its jaw edge (column 60) blue.
    assert!([84, 85].iter().any(|&y| pixel(&img, 100, y) == RED));
    assert!([59, 60].iter().any(|&x| pixel(&img, x, 100) == BLUE));
    // The relation arrow (gold) from the apple's centre towards the box's.
    assert_eq!(pixel(&img, 130, 130), [255, 200, 0]);
    mtgrasp()
        .args(["data", "show"])
        .arg(&root)
        .args(["--sample", "00042", "--format", "vmrd", "--out"])
        .arg(&out)
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "no sample \"00042\" (1 samples: 00001)",
        ));
}

#[test]
fn data_show_on_the_real_cornell_sample() {
    let Some(cornell) = mtgrasp_testutil::real_data("cornell") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pcd0100.png");
    mtgrasp()
        .args(["data", "show"])
        .arg(&cornell)
        .args(["--sample", "pcd0100", "--format", "cornell", "--out"])
        .arg(&out)
        .assert()
        .success();
    let img = load_rgb(&out).unwrap();
    assert_eq!(img.dimensions(), (640, 480));
    // pcd0100cpos.txt starts with the rectangle (253, 319.7) (309, 324) (307, 350)
    // (251, 345.7). Other rectangles cross it, so count: most pixels along its opening
    // edge p0 -> p1 are red, most along its jaw edge p1 -> p2 blue.
    let share = |a: (f64, f64), b: (f64, f64), colour: [u8; 3]| {
        let n = 40;
        let hits = (5..n - 5)
            .filter(|&i| {
                let t = i as f64 / n as f64;
                let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
                pixel(&img, x.round() as u32, y.round() as u32) == colour
            })
            .count();
        hits as f64 / (n - 10) as f64
    };
    let opening = share((253.0, 319.7), (309.0, 324.0), RED);
    let jaw = share((309.0, 324.0), (307.0, 350.0), BLUE);
    assert!(opening > 0.6 && jaw > 0.6, "opening {opening} jaw {jaw}");
}
