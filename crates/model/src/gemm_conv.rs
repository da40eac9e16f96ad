//! The network's convolutions written as matrix products of burn tensors, for training.
//!
//! burn 0.22's autodiff computes a convolution's weight gradient as another convolution,
//! whose "kernel" is the output gradient (the size of the whole feature map) over the
//! batch as its input channels; on the flex CPU backend that runs far below the GEMM rate
//! (`mtgrasp bench` profiles the training step layer by layer). Written as a product, the
//! same convolution's forward pass is one GEMM per image and its backward pass two GEMMs
//! (input and weight gradients), which burn's autodiff derives from the product itself:
//!
//! - 1x1, stride 1, no padding: `y[b] = W[c_out, c_in] . x[b][c_in, h*w]`;
//! - k x k, stride 1, padding p: the padded input's k*k shifted views stacked into columns
//!   (`cols[b][c_in*k*k, h*w]`, im2col written with slices), then the same product with
//!   `W[c_out, c_in*k*k]`; the slices' backward scatters the column gradient back.
//!
//! Other shapes (stride 2, dilation, groups) stay on burn's convolution. Inference never
//! takes this path: it is chosen by [`TrainingConv`] for weights that require gradients.

use crate::Tensor;
use burn::nn::conv::Conv2d;
use std::cell::Cell;

/// Which convolution the blocks use while training (weights that require gradients).
/// Written `"burn"` / `"gemm"` in a training configuration (`train.conv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrainingConv {
    /// burn's `conv2d` and its autodiff backward (the reference).
    #[default]
    Burn,
    /// [`conv2d_gemm`] where it applies, burn's elsewhere.
    Gemm,
}

thread_local! {
    static TRAINING_CONV: Cell<TrainingConv> = const { Cell::new(TrainingConv::Burn) };
}

/// Sets the convolution used while training on this thread (a training run sets it from
/// `train.conv` on the thread that runs the network; threads beside it, such as the tests
/// running in parallel, keep their own).
pub fn set_training_conv(c: TrainingConv) {
    TRAINING_CONV.with(|t| t.set(c));
}

/// The convolution used while training on this thread (default [`TrainingConv::Burn`]).
pub fn training_conv() -> TrainingConv {
    TRAINING_CONV.with(Cell::get)
}

/// Runs `f` with convolution `c` on this thread, then restores the one set before.
pub fn with_training_conv<T>(c: TrainingConv, f: impl FnOnce() -> T) -> T {
    let before = TRAINING_CONV.with(|t| t.replace(c));
    let out = f();
    set_training_conv(before);
    out
}

/// Whether [`conv2d_gemm`] computes `conv`: square kernel, stride 1, no dilation, one
/// group, symmetric padding of `kernel / 2` (or none for 1x1).
pub fn gemm_applies(conv: &Conv2d) -> bool {
    let [kh, kw] = conv.kernel_size;
    let pad = match conv.padding {
        burn::nn::PaddingConfig2d::Explicit(a, b, c, d) => [a, b, c, d],
        burn::nn::PaddingConfig2d::Valid => [0; 4],
        _ => return false,
    };
    kh == kw
        && kh % 2 == 1
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && pad.iter().all(|&q| q == kh / 2)
}

/// `conv`'s forward pass as a matrix product (see the module doc); call only where
/// [`gemm_applies`].
///
/// # Shapes
/// - `x`: `[batch, c_in, h, w]`
/// - output: `[batch, c_out, h, w]`
pub fn conv2d_gemm(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let [b, ci, h, w] = x.dims();
    let weight = conv.weight.val();
    let [co, _, k, _] = weight.dims();
    let cols: Tensor<3> = if k == 1 {
        x.reshape([b, ci, h * w])
    } else {
        let p = k / 2;
        let xp = x.pad([(p, p), (p, p)], burn::tensor::ops::PadMode::Constant(0.0));
        let mut views = Vec::with_capacity(k * k);
        for dy in 0..k {
            for dx in 0..k {
                views.push(xp.clone().slice([0..b, 0..ci, dy..dy + h, dx..dx + w]));
            }
        }
        // [b, ci, k*k, h, w]: channel-major then kernel position, as W's [c_in, k, k]
        Tensor::stack::<5>(views, 2).reshape([b, ci * k * k, h * w])
    };
    let wm: Tensor<3> = weight.reshape([1, co, ci * k * k]);
    let y = wm.matmul(cols).reshape([b, co, h, w]);
    match &conv.bias {
        Some(bias) => y + bias.val().reshape([1, co, 1, 1]),
        None => y,
    }
}

/// `conv` on `x`: [`conv2d_gemm`] when training with [`TrainingConv::Gemm`] and it
/// applies, burn's convolution otherwise.
pub fn conv2d_forward(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    conv2d_forward_with(training_conv(), conv, x)
}

/// [`conv2d_forward`] with the choice given instead of the process-wide one.
pub fn conv2d_forward_with(choice: TrainingConv, conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    if choice == TrainingConv::Gemm && conv.weight.val().is_require_grad() && gemm_applies(conv) {
        conv2d_gemm(conv, x)
    } else {
        conv.forward(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Device;
    use burn::nn::PaddingConfig2d;
    use burn::nn::conv::Conv2dConfig;
    use burn::tensor::TensorData;
    use proptest::prelude::*;

    fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    fn max_rel(a: &Tensor<4>, b: &Tensor<4>) -> f32 {
        let a = a.to_data().try_to_vec::<f32>().unwrap();
        let b = b.to_data().try_to_vec::<f32>().unwrap();
        assert_eq!(a.len(), b.len());
        let scale = a.iter().fold(1e-6f32, |m, x| m.max(x.abs()));
        a.iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs() / scale)
            .fold(0.0, f32::max)
    }

    /// Forward, input gradient and weight gradient of [`conv2d_gemm`] against burn's
    /// convolution, relative to the largest value of each.
    fn check(b: usize, ci: usize, co: usize, k: usize, h: usize, w: usize, bias: bool) {
        let device = Device::flex().autodiff();
        let conv = Conv2dConfig::new([ci, co], [k, k])
            .with_padding(PaddingConfig2d::Explicit(k / 2, k / 2, k / 2, k / 2))
            .with_bias(bias)
            .init(&device);
        let conv = Conv2d {
            weight: burn::module::Param::from_tensor(Tensor::from_data(
                TensorData::new(values(co * ci * k * k, 1), [co, ci, k, k]),
                &device,
            )),
            ..conv
        };
        assert!(gemm_applies(&conv));
        let x = || {
            Tensor::<4>::from_data(
                TensorData::new(values(b * ci * h * w, 2), [b, ci, h, w]),
                &device,
            )
            .require_grad()
        };
        let g: Tensor<4> = Tensor::from_data(
            TensorData::new(values(b * co * h * w, 3), [b, co, h, w]),
            &device,
        );
        let (xa, xb) = (x(), x());
        let ya = conv.forward(xa.clone());
        let yb = conv2d_gemm(&conv, xb.clone());
        assert!(max_rel(&ya, &yb) < 1e-4, "forward {}", max_rel(&ya, &yb));
        let ga = (ya * g.clone()).sum().backward();
        let gb = (yb * g).sum().backward();
        let (dxa, dxb) = (xa.grad(&ga).unwrap(), xb.grad(&gb).unwrap());
        assert!(
            max_rel(&dxa, &dxb) < 1e-4,
            "input gradient {}",
            max_rel(&dxa, &dxb)
        );
        let wv = conv.weight.val();
        let (dwa, dwb) = (wv.grad(&ga).unwrap(), wv.grad(&gb).unwrap());
        assert!(
            max_rel(&dwa, &dwb) < 1e-4,
            "weight gradient {}",
            max_rel(&dwa, &dwb)
        );
        if let Some(bv) = &conv.bias {
            let bv = bv.val();
            let (dba, dbb) = (bv.grad(&ga).unwrap(), bv.grad(&gb).unwrap());
            let (dba, dbb) = (dba.reshape([1, co, 1, 1]), dbb.reshape([1, co, 1, 1]));
            assert!(
                max_rel(&dba, &dbb) < 1e-4,
                "bias gradient {}",
                max_rel(&dba, &dbb)
            );
        }
    }

    /// The convolution shapes of the paper's networks and the demo network (channel
    /// counts and kernels as in Darknet-53 and Darknet-19 at widths 1, 1/4, 1/8; spatial
    /// sizes reduced so the test runs in seconds).
    #[test]
    fn every_network_shape_agrees_with_burns_convolution() {
        for (ci, co, k) in [
            (3, 32, 3),
            (2, 32, 3),
            (64, 32, 1),
            (32, 64, 3),
            (128, 64, 1),
            (64, 128, 3),
            (256, 128, 1),
            (512, 256, 1),
            (1024, 512, 1),
            (512, 1024, 3),
            (16, 8, 1),
            (8, 16, 3),
            (96, 48, 1),
            (48, 96, 3),
        ] {
            check(2, ci, co, k, 6, 5, false);
        }
        check(1, 64, 255, 1, 4, 4, true); // a head's output convolution
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        #[test]
        fn random_shapes_agree(b in 1usize..3, ci in 1usize..12, co in 1usize..12,
                               k in prop::sample::select(vec![1usize, 3, 5]),
                               h in 1usize..9, w in 1usize..9, bias: bool) {
            check(b, ci, co, k, h, w, bias);
        }
    }

    #[test]
    fn strided_and_inference_convolutions_stay_on_burns_path() {
        let device = Device::flex();
        let s2 = Conv2dConfig::new([4, 4], [3, 3])
            .with_stride([2, 2])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init(&device);
        assert!(!gemm_applies(&s2));
        let c = Conv2dConfig::new([4, 4], [3, 3])
            .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
            .init(&device);
        assert!(gemm_applies(&c));
        // no gradients on an inference device: burn's convolution, whatever the choice
        let x = Tensor::<4>::from_data(TensorData::new(values(64, 5), [1, 4, 4, 4]), &device);
        let same = max_rel(
            &conv2d_forward_with(TrainingConv::Gemm, &c, x.clone()),
            &c.forward(x),
        );
        assert_eq!(same, 0.0);
        assert_eq!(training_conv(), TrainingConv::Burn);
    }
}

#[cfg(test)]
mod network_tests {
    use super::*;
    use crate::{Device, ModelConfig, MultiTaskNet};
    use burn::module::Module;
    use burn::tensor::TensorData;

    /// A whole network's parameter gradients agree between the two paths.
    #[test]
    fn a_networks_gradients_agree() {
        let device = Device::flex().autodiff();
        let cfg = ModelConfig::tiny_cornell(64, crate::InputMode::Rgb);
        device.seed(3);
        let net = MultiTaskNet::new(&cfg, &device).unwrap();
        let x = || {
            Tensor::<4>::from_data(
                TensorData::new(
                    (0..2 * 3 * 64 * 64)
                        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
                        .collect::<Vec<_>>(),
                    [2, 3, 64, 64],
                ),
                &device,
            )
        };
        let grads = |choice: TrainingConv| {
            let out = with_training_conv(choice, || net.forward(x()).unwrap());
            let loss = out
                .gd
                .iter()
                .map(|o| o.clone().powi_scalar(2).mean())
                .reduce(|a, b| a + b)
                .unwrap();
            let g = loss.backward();
            let mut v = Vec::new();
            net.visit(&mut Collect {
                grads: &g,
                out: &mut v,
            });
            v
        };
        let a = grads(TrainingConv::Burn);
        let b = grads(TrainingConv::Gemm);
        assert_eq!(a.len(), b.len());
        let mut worst = 0.0f32;
        for (ga, gb) in a.iter().zip(&b) {
            let scale = ga.iter().fold(1e-12f32, |m, x| m.max(x.abs()));
            for (p, q) in ga.iter().zip(gb) {
                worst = worst.max((p - q).abs() / scale);
            }
        }
        eprintln!("worst relative gradient difference {worst}");
        assert!(worst < 1e-3, "{worst}");
    }

    struct Collect<'a> {
        grads: &'a burn::tensor::Gradients,
        out: &'a mut Vec<Vec<f32>>,
    }
    impl burn::module::ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
            if let Some(g) = param.val().grad(self.grads) {
                self.out.push(g.to_data().try_to_vec::<f32>().unwrap());
            }
        }
    }
}
