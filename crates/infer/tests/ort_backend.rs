//! The ONNX Runtime backend (feature `ort`; the library through `ORT_DYLIB_PATH`, which
//! `.ci/run` installs) predicts the scene burn predicts.

#![cfg(feature = "ort")]

use mtgrasp_data::image_io::RgbImage;
use mtgrasp_infer::{Backend, Predictor};
use mtgrasp_model::testing::randomise_rank1;
use mtgrasp_model::{Device, ModelConfig, MultiTaskNet};
use mtgrasp_scene::PostprocessConfig;

fn frame() -> RgbImage {
    RgbImage::from_fn(200, 150, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 90])
    })
}

/// The same scene from both backends: every object and grasp, scores to 1e-4.
#[test]
fn ort_and_burn_predict_the_same_scene() {
    if mtgrasp_testutil::external_tool(
        "ORT_DYLIB_PATH",
        &["libonnxruntime.so"],
        "pip install onnxruntime, then set ORT_DYLIB_PATH to its capi/libonnxruntime.so*",
    )
    .is_none()
    {
        return;
    }
    let dev = Device::flex();
    dev.seed(3);
    let cfg = ModelConfig::tiny_vmrd(64, &["a", "b"]);
    // spread rank-1 tensors: untied scores, so that both sides keep the same boxes in the
    // same order
    let net = randomise_rank1(MultiTaskNet::new(&cfg, &dev).unwrap(), 3);
    let rgb = frame();
    let post = PostprocessConfig {
        object_score_threshold: 0.001,
        grasp_score_threshold: 0.001,
        ..PostprocessConfig::default()
    };
    let burn = Predictor::new(&net, dev.clone(), post.clone());
    let ort = Predictor::new(&net, dev, post)
        .with_backend(Backend::Ort { threads: Some(1) })
        .unwrap();
    assert_eq!(ort.backend(), "ort");
    let (a, _) = burn.predict(&rgb, None).unwrap();
    let (b, _) = ort.predict(&rgb, None).unwrap();
    assert_eq!(a.objects.len(), b.objects.len());
    assert_eq!(a.grasps.len(), b.grasps.len());
    assert!(!a.grasps.is_empty());
    for (x, y) in a.grasps.iter().zip(&b.grasps) {
        assert!(
            (x.score - y.score).abs() < 1e-4,
            "{} vs {}",
            x.score,
            y.score
        );
    }
    for (x, y) in a.objects.iter().zip(&b.objects) {
        assert!(
            (x.score - y.score).abs() < 1e-4,
            "{} vs {}",
            x.score,
            y.score
        );
    }
}
