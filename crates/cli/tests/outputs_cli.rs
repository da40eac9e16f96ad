//! The output rule of every command (`mtgrasp_data::outputs`): an output never replaces an
//! input, whatever the spelling of its path, nor a file the command did not write itself
//! (without `--force`); the command refuses before any work, naming the path and what it
//! would replace. Also the duplicate image ids of `predict` and `export`'s messages and
//! file mode.

mod util;
use util::mtgrasp;

use mtgrasp_data::image_io::{RgbImage, save_rgb};
use mtgrasp_model::{Device, InputMode, ModelConfig, MultiTaskNet};
use predicates::prelude::*;
use std::path::{Path, PathBuf};

fn weights(dir: &Path) -> PathBuf {
    let p = dir.join("vmrd.safetensors");
    let cfg = ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES);
    MultiTaskNet::new(&cfg, &Device::flex())
        .unwrap()
        .save(&p)
        .unwrap();
    p
}

fn image(path: &Path) {
    let (w, h) = (40, 30);
    let px: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i % w * 3 % 256) as u8, (i / w * 5 % 256) as u8, 90])
        .collect();
    save_rgb(path, &RgbImage::from_raw(w, h, px).unwrap()).unwrap();
}

fn predict(w: &Path, extra: &[&std::ffi::OsStr]) -> assert_cmd::assert::Assert {
    mtgrasp()
        .args(["predict", "--weights"])
        .arg(w)
        .args(extra)
        .assert()
}

/// `predict --image DIR/scene.png --out DIR` used to replace the image with its drawing,
/// and `--depth B/s.png --out B` the depth file; by any spelling of the folder, they are
/// refused before any work and the inputs are untouched.
#[test]
fn predict_never_replaces_its_image_or_depth() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(root.path());
    let dir = root.path().join("dir");
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    let scene = dir.join("scene.png");
    image(&scene);
    let before = std::fs::read(&scene).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(&dir, root.path().join("link")).unwrap();
    let spellings = [dir.clone(), dir.join("sub/.."), root.path().join("link")];
    for out in spellings.iter().filter(|p| p.exists()) {
        for force in [false, true] {
            let mut args = vec![
                "--image".as_ref(),
                scene.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
            ];
            if force {
                args.push("--force".as_ref());
            }
            predict(&w, &args)
                .failure()
                .stderr(predicate::str::contains("scene.png"))
                .stderr(predicate::str::contains("would replace the input"))
                .stderr(predicate::str::contains("--image"));
        }
    }
    assert_eq!(std::fs::read(&scene).unwrap(), before);
    assert!(!dir.join("predictions.jsonl").exists());
    assert!(!dir.join(".mtgrasp-outputs").exists());

    // The depth file: image in one folder, its depth `s.png` in B, --out B.
    let a = root.path().join("a");
    let b = root.path().join("b");
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    image(&a.join("s.png"));
    image(&b.join("s.png"));
    let depth_before = std::fs::read(b.join("s.png")).unwrap();
    predict(
        &w,
        &[
            "--image".as_ref(),
            a.join("s.png").as_os_str(),
            "--depth".as_ref(),
            b.join("s.png").as_os_str(),
            "--out".as_ref(),
            b.as_os_str(),
        ],
    )
    .failure()
    .stderr(predicate::str::contains("s.png"))
    .stderr(predicate::str::contains("--depth"));
    // The same through folders: --depth B finds B/s.png.
    predict(
        &w,
        &[
            "--image".as_ref(),
            a.as_os_str(),
            "--depth".as_ref(),
            b.as_os_str(),
            "--out".as_ref(),
            b.as_os_str(),
            "--force".as_ref(),
        ],
    )
    .failure()
    .stderr(predicate::str::contains("--out is the --depth folder"));
    assert_eq!(std::fs::read(b.join("s.png")).unwrap(), depth_before);
}

/// A file in --out that predict did not write is replaced only with --force; what predict
/// wrote there it replaces on the next run.
#[test]
fn predict_replaces_only_its_own_files_without_force() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(root.path());
    let img = root.path().join("00001.png");
    image(&img);
    let out = root.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("00001.png"), b"someone's picture").unwrap();
    let args = [
        "--image".as_ref(),
        img.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    predict(&w, &args)
        .failure()
        .stderr(predicate::str::contains("00001.png"))
        .stderr(predicate::str::contains("not written by `mtgrasp predict`"))
        .stderr(predicate::str::contains("--force"));
    assert_eq!(
        std::fs::read(out.join("00001.png")).unwrap(),
        b"someone's picture"
    );
    let mut forced = args.to_vec();
    forced.push("--force".as_ref());
    predict(&w, &forced).success();
    assert_ne!(
        std::fs::read(out.join("00001.png")).unwrap(),
        b"someone's picture"
    );
    // Its own files are its to replace.
    predict(&w, &args).success();
    // `draw` did not write them.
    mtgrasp()
        .args(["draw", "--pred"])
        .arg(out.join("predictions.jsonl"))
        .arg("--images")
        .arg(root.path())
        .arg("--out")
        .arg(&out)
        .assert()
        .failure()
        .stderr(predicate::str::contains("not written by `mtgrasp draw`"));
}

/// `01121.jpg` and `01121.png` in one folder used to give two records with the same id
/// and one picture over the other: refused, naming both, before any work.
#[test]
fn predict_refuses_two_images_with_one_id() {
    let root = tempfile::tempdir().unwrap();
    let w = weights(root.path());
    let imgs = root.path().join("imgs");
    std::fs::create_dir_all(&imgs).unwrap();
    image(&imgs.join("01121.png"));
    image(&imgs.join("01121.jpg"));
    image(&imgs.join("01122.png"));
    let out = root.path().join("out");
    predict(
        &w,
        &[
            "--image".as_ref(),
            imgs.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ],
    )
    .failure()
    .stderr(predicate::str::contains("01121.jpg"))
    .stderr(predicate::str::contains("01121.png"))
    .stderr(predicate::str::contains("same image id \"01121\""));
    assert!(!out.exists());
}

/// `export` used to replace any file (a JPEG too) and wrote mode 0600; `--out newdir/`
/// said only "Not a directory".
#[test]
fn export_refuses_existing_files_and_writes_usual_permissions() {
    let root = tempfile::tempdir().unwrap();
    let p = root.path().join("cornell.safetensors");
    MultiTaskNet::new(
        &ModelConfig::tiny_cornell(64, InputMode::Rgd),
        &Device::flex(),
    )
    .unwrap()
    .save(&p)
    .unwrap();
    let photo = root.path().join("photo.jpg");
    std::fs::write(&photo, b"\xff\xd8 a photo").unwrap();
    let export = |out: &Path, force: bool| {
        let mut c = mtgrasp();
        c.args(["export", "--weights"])
            .arg(&p)
            .arg("--out")
            .arg(out);
        if force {
            c.arg("--force");
        }
        c.assert()
    };
    export(&photo, false)
        .failure()
        .stderr(predicate::str::contains("photo.jpg"))
        .stderr(predicate::str::contains("--force"));
    assert_eq!(std::fs::read(&photo).unwrap(), b"\xff\xd8 a photo");
    // The weights are never replaced, --force or not, by any spelling.
    let sub = root.path().join("sub");
    std::fs::create_dir_all(&sub).unwrap();
    export(&sub.join("../cornell.safetensors"), true)
        .failure()
        .stderr(predicate::str::contains("would replace the input"));
    let onnx = root.path().join("net.onnx");
    export(&onnx, false).success();
    let plain = root.path().join("plain");
    std::fs::File::create(&plain).unwrap();
    assert_eq!(
        std::fs::metadata(&onnx).unwrap().permissions(),
        std::fs::metadata(&plain).unwrap().permissions(),
        "the mode of any file the process makes (0644 with the usual umask)"
    );
    export(&onnx, false)
        .failure()
        .stderr(predicate::str::contains("--force"));
    export(&onnx, true).success();
    let mut slash = root.path().join("newdir").into_os_string();
    slash.push("/");
    export(Path::new(&slash), false)
        .failure()
        .stderr(predicate::str::contains("names a folder"))
        .stderr(predicate::str::contains("Not a directory").not());
}

/// A VMRD-format set with one 64x48 image and one box.
fn write_vmrd(root: &Path) {
    for d in ["Annotations", "Grasps", "JPEGImages", "ImageSets/Main"] {
        std::fs::create_dir_all(root.join(d)).unwrap();
    }
    let xml = r#"<annotation>
  <filename>00001.jpg</filename>
  <size><width>64</width><height>48</height><depth>3</depth></size>
  <object><name>box</name><difficult>0</difficult>
    <bndbox><xmin>11</xmin><ymin>11</ymin><xmax>41</xmax><ymax>31</ymax></bndbox>
    <index>1</index><father/><children/></object>
</annotation>
"#;
    std::fs::write(root.join("Annotations/00001.xml"), xml).unwrap();
    std::fs::write(root.join("Grasps/00001.txt"), "20 15 30 15 30 25 20 25 1\n").unwrap();
    std::fs::write(root.join("ImageSets/Main/trainval.txt"), "00001\n").unwrap();
    std::fs::write(root.join("ImageSets/Main/test.txt"), "").unwrap();
    image(&root.join("JPEGImages/00001.jpg"));
}

/// `data show` replaces an existing picture only with --force, and never the sample's
/// own image (here through a link named `.png`).
#[test]
fn data_show_refuses_existing_files_and_its_image() {
    let root = tempfile::tempdir().unwrap();
    let data = root.path().join("vmrd");
    write_vmrd(&data);
    let out = root.path().join("show.png");
    std::fs::write(&out, b"kept").unwrap();
    let show = |out: &Path, force: bool| {
        let mut c = mtgrasp();
        c.args(["data", "show"])
            .arg(&data)
            .args(["--sample", "00001", "--out"])
            .arg(out);
        if force {
            c.arg("--force");
        }
        c.assert()
    };
    show(&out, false)
        .failure()
        .stderr(predicate::str::contains("show.png"))
        .stderr(predicate::str::contains("--force"));
    assert_eq!(std::fs::read(&out).unwrap(), b"kept");
    show(&out, true).success();
    #[cfg(unix)]
    {
        let image = data.join("JPEGImages/00001.jpg");
        let before = std::fs::read(&image).unwrap();
        let link = root.path().join("link.png");
        std::os::unix::fs::symlink(&image, &link).unwrap();
        show(&link, true)
            .failure()
            .stderr(predicate::str::contains("would replace the input"))
            .stderr(predicate::str::contains("the sample's image"));
        assert_eq!(std::fs::read(&image).unwrap(), before);
    }
}
