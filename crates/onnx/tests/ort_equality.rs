//! The exported graph run by ONNX Runtime (feature `ort`; the library from
//! `ORT_DYLIB_PATH`) gives the burn network's head outputs to 1e-4 (as
//! `tract_equality.rs`), for the paper's Cornell and VMRD nets and a trained tiny net.
//! Without the library the test is skipped, and fails under CI (`.ci/run` installs it).

#![cfg(feature = "ort")]

mod common;

use common::{assert_close, burn_outputs, corpus, random_input, randomised};
use mtgrasp_model::{Device, ModelConfig, MultiTaskNet};
use mtgrasp_onnx::output_names;
use mtgrasp_onnx::runtime::OrtNetwork;

fn check(net: &MultiTaskNet, x: Vec<f32>, size: usize, what: &str) {
    let c = net.config().input.mode.channels();
    let expected = burn_outputs(net, &x, size);
    let ort = OrtNetwork::new(net, Some(2)).unwrap();
    let got = ort.run(x, [1, c, size, size]).unwrap();
    assert_eq!(got.len(), expected.len(), "{what}");
    for (((dims, g), e), name) in got.iter().zip(&expected).zip(output_names(net.config())) {
        assert_close(g, dims, e, &format!("{what} {name}"));
    }
}

fn library() -> bool {
    mtgrasp_testutil::external_tool(
        "ORT_DYLIB_PATH",
        &["libonnxruntime.so"],
        "pip install onnxruntime, then set ORT_DYLIB_PATH to its capi/libonnxruntime.so*",
    )
    .is_some()
}

#[test]
fn onnx_runtime_matches_burn() {
    if !library() {
        return;
    }
    let net = randomised(&ModelConfig::cornell_paper(), 1);
    check(&net, random_input(3, 96, 2), 96, "cornell_paper");
    let net = randomised(&ModelConfig::vmrd_paper(), 3);
    check(&net, random_input(3, 96, 4), 96, "vmrd_paper");
    let net = MultiTaskNet::load(&corpus("vmrd-tiny-narrow.safetensors"), &Device::flex()).unwrap();
    let size = net.config().input.size;
    let c = net.config().input.mode.channels();
    check(&net, random_input(c, size, 5), size, "vmrd-tiny-narrow");
}
