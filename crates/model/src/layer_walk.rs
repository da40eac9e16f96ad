//! The network's forward pass one operation at a time, with a hook around each: what the
//! speed bench uses to see where a forward pass or a training step spends its time.
//!
//! [`walk`] runs the same operations as [`MultiTaskNet::forward`], in the same order, but
//! hands each one (a convolution, a batch norm, a leaky ReLU, a residual add, a pooling, an
//! upsampling, a concatenation, a head's output convolution) to a [`LayerHook`] together
//! with its inputs. [`PassThrough`] only runs them: its outputs are the network's (a test
//! below keeps that true), so a hook that times the operations times the real network.

use crate::{Backbone, ConvBnLeaky, HeadOutputs, MultiTaskNet, Tensor};

/// Called once per operation of the forward pass.
pub trait LayerHook {
    /// Runs `op` on `inputs` and returns its output (a hook may also time it, or run it
    /// again on copies of the inputs). `kind` names the operation's kind, for example
    /// `"conv 3x3"`, `"conv 3x3 stride 2"`, `"batch norm"`, `"leaky ReLU"`.
    fn layer(
        &mut self,
        kind: &str,
        inputs: Vec<Tensor<4>>,
        op: &dyn Fn(Vec<Tensor<4>>) -> Tensor<4>,
    ) -> Tensor<4>;
}

/// A hook that only runs each operation.
#[derive(Debug, Default, Clone, Copy)]
pub struct PassThrough;

impl LayerHook for PassThrough {
    fn layer(
        &mut self,
        _kind: &str,
        inputs: Vec<Tensor<4>>,
        op: &dyn Fn(Vec<Tensor<4>>) -> Tensor<4>,
    ) -> Tensor<4> {
        op(inputs)
    }
}

fn one(mut inputs: Vec<Tensor<4>>) -> Tensor<4> {
    inputs.swap_remove(0)
}

fn two(inputs: Vec<Tensor<4>>) -> (Tensor<4>, Tensor<4>) {
    let mut it = inputs.into_iter();
    match (it.next(), it.next()) {
        (Some(a), Some(b)) => (a, b),
        // walk() always passes two inputs to a two-input operation
        _ => unreachable!("a two-input operation was given fewer inputs"),
    }
}

/// The name of a convolution's kind: `conv KxK`, with ` stride S` when `S > 1`.
pub fn conv_kind(m: &ConvBnLeaky) -> String {
    let k = m.conv.kernel_size[0];
    if m.conv.stride[0] > 1 {
        format!("conv {k}x{k} stride {}", m.conv.stride[0])
    } else {
        format!("conv {k}x{k}")
    }
}

fn conv_bn_leaky(hook: &mut impl LayerHook, x: Tensor<4>, m: &ConvBnLeaky) -> Tensor<4> {
    let y = hook.layer(&conv_kind(m), vec![x], &|i| {
        crate::gemm_conv::conv2d_forward(&m.conv, one(i))
    });
    let y = match &m.bn {
        Some(bn) => hook.layer("batch norm", vec![y], &|i| bn.forward(one(i))),
        None => y,
    };
    let slope = m.negative_slope;
    hook.layer("leaky ReLU", vec![y], &|i| {
        burn::tensor::activation::leaky_relu(one(i), slope)
    })
}

/// Runs `net` on `x` one operation at a time through `hook`.
///
/// The input is not checked as [`MultiTaskNet::forward`] checks it: give it a
/// `[batch, channels, h, w]` tensor with `h`, `w` multiples of 32.
pub fn walk(net: &MultiTaskNet, x: Tensor<4>, hook: &mut impl LayerHook) -> HeadOutputs {
    let mut outs = Vec::new();
    match &net.backbone {
        Backbone::Darknet53(n) => {
            let mut x = conv_bn_leaky(hook, x, &n.stem);
            for s in &n.stages {
                x = conv_bn_leaky(hook, x, &s.down);
                for b in &s.blocks {
                    let y = conv_bn_leaky(hook, x.clone(), &b.reduce);
                    let y = conv_bn_leaky(hook, y, &b.expand);
                    x = hook.layer("residual add", vec![x, y], &|i| {
                        let (a, b) = two(i);
                        a + b
                    });
                }
                outs.push(x.clone());
            }
        }
        Backbone::Darknet19(n) => {
            let mut x = x;
            for (i, s) in n.stages.iter().enumerate() {
                if i > 0 {
                    x = hook.layer("max pool", vec![x], &|i| {
                        crate::backbone::max_pool(&n.pool, one(i))
                    });
                }
                for c in &s.convs {
                    x = conv_bn_leaky(hook, x, c);
                }
                outs.push(x.clone());
            }
        }
    }
    // the last three stages are at strides 8, 16 and 32 (as Backbone::forward)
    let k = outs.len();
    let lateral = [
        outs[k - 1].clone(),
        outs[k - 2].clone(),
        outs[k - 3].clone(),
    ];
    let mut feats: Vec<Tensor<4>> = Vec::with_capacity(net.neck.sets.len());
    for (i, set) in net.neck.sets.iter().enumerate() {
        let mut x = if i == 0 {
            lateral[0].clone()
        } else {
            let y = conv_bn_leaky(hook, feats[i - 1].clone(), &net.neck.laterals[i - 1]);
            let up = hook.layer("upsample x2", vec![y], &|i| net.neck.upsample_x2(one(i)));
            hook.layer("concat", vec![up, lateral[i].clone()], &|i| {
                Tensor::cat(i, 1)
            })
        };
        for c in &set.convs {
            x = conv_bn_leaky(hook, x, c);
        }
        feats.push(x);
    }
    let mut head = |h: &crate::PredictionHead, f: &Tensor<4>| {
        let y = conv_bn_leaky(hook, f.clone(), &h.feature);
        hook.layer("conv 1x1 + bias (head output)", vec![y], &|i| {
            crate::gemm_conv::conv2d_forward(&h.output, one(i))
        })
    };
    let od = net
        .od_heads
        .iter()
        .zip(&feats)
        .map(|(h, f)| head(h, f))
        .collect();
    let gd = net
        .gd_heads
        .iter()
        .zip(&net.config().gd.scales)
        .map(|(h, &s)| head(h, &feats[s - 1]))
        .collect();
    HeadOutputs { od, gd }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ModelConfig;
    use burn::tensor::TensorData;

    fn max_abs_diff(a: &Tensor<4>, b: &Tensor<4>) -> f32 {
        let a = a.to_data().try_to_vec::<f32>().unwrap();
        let b = b.to_data().try_to_vec::<f32>().unwrap();
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    /// The walk is the network's forward pass: the same outputs for both backbones, and
    /// every operation kind the profiles name.
    #[test]
    fn walking_gives_the_forward_pass() {
        struct Kinds(std::collections::BTreeSet<String>);
        impl LayerHook for Kinds {
            fn layer(
                &mut self,
                kind: &str,
                inputs: Vec<Tensor<4>>,
                op: &dyn Fn(Vec<Tensor<4>>) -> Tensor<4>,
            ) -> Tensor<4> {
                self.0.insert(kind.to_string());
                op(inputs)
            }
        }
        let device = crate::Device::flex();
        for cfg in [
            ModelConfig::tiny_vmrd(64, &["box", "cup"]),
            ModelConfig::tiny_cornell(64, crate::InputMode::Rgd),
        ] {
            let net = MultiTaskNet::new(&cfg, &device).unwrap();
            let c = cfg.input.mode.channels();
            let s = 64;
            let values: Vec<f32> = (0..c * s * s).map(|i| (i % 97) as f32 / 97.0).collect();
            let x = Tensor::<4>::from_data(TensorData::new(values, [1, c, s, s]), &device);
            let want = net.forward(x.clone()).unwrap();
            let mut kinds = Kinds(Default::default());
            let got = walk(&net, x, &mut kinds);
            assert_eq!(want.od.len(), got.od.len());
            assert_eq!(want.gd.len(), got.gd.len());
            for (a, b) in want
                .od
                .iter()
                .chain(&want.gd)
                .zip(got.od.iter().chain(&got.gd))
            {
                assert_eq!(a.dims(), b.dims());
                assert_eq!(max_abs_diff(a, b), 0.0);
            }
            for k in ["batch norm", "leaky ReLU", "conv 1x1 + bias (head output)"] {
                assert!(kinds.0.contains(k), "{k} missing from {:?}", kinds.0);
            }
        }
    }
}
