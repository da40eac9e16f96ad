//! `mtgrasp predict --device wgpu:cpu` writes the predictions file that flex writes, up to
//! score rounding (this crate's dev-dependency turns on `mtgrasp-model/wgpu`; runs on Mesa's lavapipe where there is no GPU, see
//! crates/train/tests/wgpu_agreement.rs; `MTGRASP_TEST_WGPU_DEVICE` names another adapter).

mod util;
use util::{fixture, mtgrasp};

use mtgrasp_data::image_io::{DepthImage, save_depth_tiff};
use mtgrasp_model::testing::seeded_net_with_gain;
use mtgrasp_model::{Device, InputMode, ModelConfig};
use mtgrasp_scene::{PredictionRecord, read_predictions};
use std::path::{Path, PathBuf};

/// The adapter's name, or `None` (skipped; a failure under CI) without one.
fn wgpu_name() -> Option<String> {
    match mtgrasp_model::testing::wgpu_test_device() {
        Ok((name, _)) => Some(name),
        Err(why) => mtgrasp_testutil::unavailable(&why),
    }
}

fn predict(
    weights: &Path,
    image: &Path,
    depth: Option<&Path>,
    device: &str,
    out: &Path,
) -> Vec<PredictionRecord> {
    let mut cmd = mtgrasp();
    cmd.args(["predict", "--weights"])
        .arg(weights)
        .arg("--image")
        .arg(image)
        .args(["--device", device, "--out"])
        .arg(out);
    if let Some(d) = depth {
        cmd.arg("--depth").arg(d);
    }
    cmd.assert().success();
    read_predictions(&out.join("predictions.jsonl")).unwrap()
}

/// Entries scoring this close to the file's 0.01 cut-off may be on one side of it on one
/// backend and on the other side on the other.
const NEAR_CUTOFF: f32 = 0.0101;
/// Scores agree to this, plus SCORE_REL of the score.
const SCORE_TOL: f32 = 1e-4;
const SCORE_REL: f32 = 1e-3;
/// Pixel coordinates agree to this, plus PIXEL_REL of the coordinate's size: the random
/// network's boxes come out of exp() of its regression outputs, so the two backends'
/// float sums (which differ with the CPU's GEMM kernel: AVX-512 on one machine, AVX2 on
/// another) and lavapipe's exp() give differences that grow with the box; measured here
/// (AVX-512): at most 5.6e-4 of the size. A wrong layer is off by far more.
const PIXEL_TOL: f64 = 1e-2;
const PIXEL_REL: f64 = 5e-3;

fn score_close(a: f32, b: f32) -> bool {
    (a - b).abs() <= SCORE_TOL + SCORE_REL * a.abs().max(b.abs())
}

fn pixel_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= PIXEL_TOL + PIXEL_REL * a.abs().max(b.abs())
}

fn corners_close(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    a.iter()
        .zip(b)
        .all(|(p, q)| pixel_close(p[0], q[0]) && pixel_close(p[1], q[1]))
}

/// The largest coordinate difference between two boxes or corner lists.
fn worst_pixel(a: impl IntoIterator<Item = f64>, b: impl IntoIterator<Item = f64>) -> f64 {
    a.into_iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The largest coordinate difference over the coordinate's size (at least 1 px).
fn worst_relative(a: impl IntoIterator<Item = f64>, b: impl IntoIterator<Item = f64>) -> f64 {
    a.into_iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(1.0))
        .fold(0.0, f64::max)
}

/// Every grasp and object of `a` has a twin in `b` (same class, close score and
/// geometry), except entries next to the cut-off; returns how many were matched. A
/// failure names the nearest entry of `b` of the same class and how far it is. Also
/// returns the largest relative coordinate difference between twins.
fn assert_same_predictions(a: &PredictionRecord, b: &PredictionRecord) -> (usize, f64) {
    let mut matched = 0;
    let mut worst = 0.0f64;
    let flat = |c: &[[f64; 2]; 4]| c.iter().flatten().copied().collect::<Vec<_>>();
    for g in &a.grasps {
        let twin = b.grasps.iter().find(|h| {
            score_close(g.score, h.score)
                && g.class == h.class
                && corners_close(&g.corners, &h.corners)
        });
        if let Some(h) = twin {
            worst = worst.max(worst_relative(flat(&g.corners), flat(&h.corners)));
        } else if g.score >= NEAR_CUTOFF {
            let nearest = b
                .grasps
                .iter()
                .filter(|h| h.class == g.class)
                .map(|h| (worst_pixel(flat(&g.corners), flat(&h.corners)), h.score))
                .min_by(|x, y| x.0.total_cmp(&y.0));
            panic!(
                "grasp {g:?} has no twin on wgpu; nearest of its class (pixels off, score): {nearest:?}"
            );
        }
        matched += usize::from(twin.is_some());
    }
    for o in &a.objects {
        let twin = b.objects.iter().find(|p| {
            score_close(o.score, p.score)
                && o.class == p.class
                && o.bbox.iter().zip(&p.bbox).all(|(x, y)| pixel_close(*x, *y))
        });
        if let Some(p) = twin {
            worst = worst.max(worst_relative(o.bbox, p.bbox));
        } else if o.score >= NEAR_CUTOFF {
            let nearest = b
                .objects
                .iter()
                .filter(|p| p.class == o.class)
                .map(|p| (worst_pixel(o.bbox, p.bbox), p.score))
                .min_by(|x, y| x.0.total_cmp(&y.0));
            panic!(
                "object {o:?} has no twin on wgpu; nearest of its class (pixels off, score): {nearest:?}"
            );
        }
        matched += usize::from(twin.is_some());
    }
    let count = |r: &PredictionRecord| {
        r.grasps.iter().filter(|g| g.score >= NEAR_CUTOFF).count()
            + r.objects.iter().filter(|o| o.score >= NEAR_CUTOFF).count()
    };
    assert_eq!(count(a), count(b), "entries above the cut-off");
    (matched, worst)
}

fn saved(dir: &Path, name: &str, cfg: &ModelConfig) -> PathBuf {
    let p = dir.join(name);
    // Drawn from the seed alone (burn's initialisers share one generator with the test
    // running beside this one: a different network each run), with He's gain so that the
    // scores follow the image instead of tying between neighbouring cells (at gain 1 the
    // two backends' NMS kept different cells of a tie, 8 input pixels apart at the same
    // score): distinct, untied scores, so that both backends' NMS keeps the same
    // detections.
    seeded_net_with_gain(cfg, &Device::flex(), 21, 6f32.sqrt())
        .unwrap()
        .save(&p)
        .unwrap();
    p
}

#[test]
fn predict_on_wgpu_writes_what_flex_writes() {
    let Some(wgpu) = wgpu_name() else { return };
    let root = tempfile::tempdir().unwrap();
    let image = fixture("cornell").join("pcd0177r.png");
    // The multi-task network letterboxes its input: a 640x480 frame gets uniform bands,
    // whose cells all score alike, and the two backends broke those ties differently (one
    // detection a cell, 53 px, apart at the same score). A square crop has no bands.
    let square = root.path().join("pcd0177r-square.png");
    image::open(&image)
        .unwrap()
        .crop_imm(80, 0, 480, 480)
        .save(&square)
        .unwrap();
    let vmrd = saved(
        root.path(),
        "vmrd.safetensors",
        &ModelConfig::tiny_vmrd(96, &mtgrasp_data::VMRD_CLASSES),
    );
    let cornell = saved(
        root.path(),
        "cornell.safetensors",
        &ModelConfig::tiny_cornell(96, InputMode::Rgd),
    );
    let depth = root.path().join("pcd0177d.tiff");
    let ramp = (0..640 * 480)
        .map(|i| 0.6 + (i % 640) as f32 * 1e-4)
        .collect();
    save_depth_tiff(&depth, &DepthImage::from_vec(640, 480, ramp).unwrap()).unwrap();
    for (what, weights, image, depth) in [
        ("multi-task", &vmrd, &square, None),
        ("Cornell RG-D", &cornell, &image, Some(depth.as_path())),
    ] {
        let a = predict(
            weights,
            image,
            depth,
            "flex",
            &root.path().join(format!("{what}-flex")),
        );
        let b = predict(
            weights,
            image,
            depth,
            &wgpu,
            &root.path().join(format!("{what}-wgpu")),
        );
        assert_eq!(a.len(), 1);
        assert_eq!(b.len(), 1);
        let (matched, worst) = assert_same_predictions(&a[0], &b[0]);
        assert!(
            matched > 0,
            "{what}: nothing predicted, the comparison is empty"
        );
        eprintln!(
            "{what}: {matched} entries agree, twins' coordinates at most {worst:.1e} of their size apart"
        );
    }
}

/// Outside a desktop session (no `XDG_RUNTIME_DIR`, no Wayland display), Mesa's Vulkan
/// device-select layer made libwayland print "XDG_RUNTIME_DIR is invalid or not set" twice
/// for every adapter enumeration; the binary now gives itself a private runtime folder
/// (src/headless.rs) and stderr holds only its own lines.
#[test]
fn a_headless_wgpu_run_prints_nothing_of_mesa() {
    let Some(wgpu) = wgpu_name() else { return };
    let root = tempfile::tempdir().unwrap();
    let weights = saved(
        root.path(),
        "vmrd.safetensors",
        &ModelConfig::tiny_vmrd(96, &mtgrasp_data::VMRD_CLASSES),
    );
    let out = mtgrasp()
        .args(["predict", "--weights"])
        .arg(&weights)
        .arg("--image")
        .arg(fixture("cornell").join("pcd0177r.png"))
        .args(["--device", &wgpu, "--out"])
        .arg(root.path().join("out"))
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env("TMPDIR", root.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let made = std::fs::read_dir(root.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .any(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with("mtgrasp-runtime-")
        });
    assert!(made, "no private runtime folder in TMPDIR");
}
