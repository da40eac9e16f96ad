//! The exported graph, run by tract (pure Rust), gives the burn network's head outputs to
//! 1e-4 (relative to the output's scale: `|onnx - burn| <= 1e-4 * max(1, max |burn|)`),
//! on random and real inputs, for the paper's Cornell GD net and VMRD net (full layer
//! lists at a small input so the test runs in seconds), trained tiny nets, and nearest
//! upsampling. Batch norm statistics are randomised first so that folding is exercised
//! (a fresh net's are the identity).

mod common;

use common::{assert_close, burn_outputs, corpus, random_input, randomised};
use mtgrasp_data::cornell::read_pcd_depth;
use mtgrasp_data::image_io::load_rgb;
use mtgrasp_model::{
    Device, InputMode, InputTransform, ModelConfig, MultiTaskNet, UpsampleMode, prepare_chw,
};
use mtgrasp_onnx::{ExportOptions, export, output_names, to_bytes};
use tract_onnx::prelude::*;

/// Runs `x` (`[1, c, size, size]`) through burn and through the exported graph in tract,
/// and checks every output.
fn check(net: &MultiTaskNet, x: Vec<f32>, size: usize, what: &str) {
    let cfg = net.config();
    let c = cfg.input.mode.channels();
    let expected = burn_outputs(net, &x, size);
    let bytes = to_bytes(&export(net, &ExportOptions::default()).unwrap());
    let model = tract_onnx::onnx()
        .model_for_read(&mut bytes.as_slice())
        .unwrap()
        .with_input_fact(0, f32::fact([1, c, size, size]).into())
        .unwrap()
        .into_optimized()
        .unwrap()
        .into_runnable()
        .unwrap();
    let input = tract_onnx::prelude::Tensor::from_shape(&[1, c, size, size], &x).unwrap();
    let got = model.run(tvec!(input.into())).unwrap();
    let names = output_names(cfg);
    assert_eq!(got.len(), expected.len(), "{what}: outputs {names:?}");
    for ((g, e), name) in got.iter().zip(&expected).zip(&names) {
        let g = g.to_plain_array_view::<f32>().unwrap();
        let values: Vec<f32> = g.iter().copied().collect();
        assert_close(&values, g.shape(), e, &format!("{what} {name}"));
    }
}

#[test]
fn paper_cornell_gd_net() {
    let cfg = ModelConfig::cornell_paper();
    let net = randomised(&cfg, 1);
    check(&net, random_input(3, 96, 2), 96, "cornell_paper random");
}

#[test]
fn paper_vmrd_net() {
    let cfg = ModelConfig::vmrd_paper();
    let net = randomised(&cfg, 3);
    check(&net, random_input(3, 96, 4), 96, "vmrd_paper random");
}

#[test]
fn a_network_folded_for_inference_exports_the_same_function() {
    // a network folded for burn inference (bench times one) exports the same graph
    let net = randomised(&ModelConfig::tiny_vmrd(64, &["a", "b"]), 9);
    let x = random_input(3, 64, 10);
    let plain = burn_outputs(&net, &x, 64);
    let folded = net.fold_batch_norm();
    for ((shape, v), expected) in burn_outputs(&folded, &x, 64).iter().zip(&plain) {
        assert_close(v, shape, expected, "folded burn vs plain burn");
    }
    check(&folded, x, 64, "tiny vmrd folded");
}

#[test]
fn tiny_nets_with_nearest_upsampling_and_rgbd() {
    let mut cfg = ModelConfig::tiny_vmrd(64, &["a", "b", "c"]);
    cfg.gd.scales = vec![1, 2, 3];
    cfg.gd.size_anchors.push(vec![[33.0, 33.0], [20.0, 60.0]]);
    cfg.neck.upsample = UpsampleMode::Nearest;
    cfg.input.mode = InputMode::Rgbd;
    let net = randomised(&cfg, 5);
    check(&net, random_input(4, 64, 6), 64, "tiny vmrd nearest rgbd");
    let net = randomised(&ModelConfig::tiny_cornell(96, InputMode::Rgd), 7);
    check(&net, random_input(3, 96, 8), 96, "tiny cornell");
}

#[test]
fn trained_nets_on_a_real_cornell_image() {
    // two narrow networks trained a few steps (real batch norm statistics), on a real
    // Cornell image and its point cloud prepared as `predict` prepares them
    let fixtures = mtgrasp_testutil::fixture("cornell");
    let rgb = load_rgb(&fixtures.join("pcd0177r.png")).unwrap();
    let (w, h) = rgb.dimensions();
    let depth = read_pcd_depth(&fixtures.join("pcd0177.txt"), w, h).unwrap();
    for name in [
        "cornell-tiny-narrow.safetensors",
        "vmrd-tiny-narrow.safetensors",
    ] {
        let net = MultiTaskNet::load(&corpus(name), &Device::flex()).unwrap();
        let cfg = net.config().clone();
        let transform = InputTransform::for_image(w, h, &cfg);
        let depth = cfg.input.mode.needs_depth().then_some(&depth);
        let x = prepare_chw(&rgb, depth, &transform, &cfg).unwrap();
        check(&net, x, cfg.input.size, name);
        let c = cfg.input.mode.channels();
        check(
            &net,
            random_input(c, cfg.input.size, 9),
            cfg.input.size,
            name,
        );
    }
}

#[test]
fn unsupported_opsets_are_refused() {
    let net = randomised(&ModelConfig::tiny_cornell(64, InputMode::Rgd), 1);
    let e = export(&net, &ExportOptions { opset: 11 }).unwrap_err();
    assert!(e.to_string().contains("opset 11 is not supported"), "{e}");
}
