//! Shared by the equality tests: networks with randomised batch norm statistics, inputs,
//! the burn outputs and the comparison.

#![allow(dead_code)] // each test file uses its part

use burn::tensor::TensorData;
use mtgrasp_model::{Device, ModelConfig, MultiTaskNet, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A network of `cfg` drawn from `seed` with its rank-1 tensors spread (batch-norm
/// statistics, biases): `mtgrasp_model::testing::randomise_rank1`.
pub fn randomised(cfg: &ModelConfig, seed: u64) -> MultiTaskNet {
    let dev = Device::flex();
    dev.seed(seed);
    mtgrasp_model::testing::randomise_rank1(MultiTaskNet::new(cfg, &dev).unwrap(), seed)
}

pub fn random_input(c: usize, size: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..c * size * size)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

/// The burn network's outputs for `x` (`[1, c, size, size]`), OD then GD, as
/// (shape, values).
pub fn burn_outputs(net: &MultiTaskNet, x: &[f32], size: usize) -> Vec<(Vec<usize>, Vec<f32>)> {
    let c = net.config().input.mode.channels();
    let out = net
        .forward(Tensor::from_data(
            TensorData::new(x.to_vec(), [1, c, size, size]),
            &Device::flex(),
        ))
        .unwrap();
    out.od
        .into_iter()
        .chain(out.gd)
        .map(|t| {
            (
                t.dims().to_vec(),
                t.into_data().try_to_vec::<f32>().unwrap(),
            )
        })
        .collect()
}

/// `|got - expected| <= 1e-4 * max(1, max |expected|)` for every value.
pub fn assert_close(
    got: &[f32],
    got_shape: &[usize],
    expected: &(Vec<usize>, Vec<f32>),
    what: &str,
) {
    let (dims, e) = expected;
    assert_eq!(got_shape, &dims[..], "{what}: shape");
    let scale = e.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    let worst = got
        .iter()
        .zip(e)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= 1e-4 * scale,
        "{what}: max |onnx - burn| = {worst} (output scale {scale})"
    );
}

pub fn corpus(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus/weights_header")
        .join(name)
}
