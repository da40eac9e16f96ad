//! Darknet-53 and Darknet-19 feature extractors, built from a [`BackboneConfig`].

use crate::blocks::{ConvBnLeaky, ConvBnLeakyConfig, Residual};
use crate::config::{BackboneConfig, BackboneKind};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::prelude::*;

/// Backbone features at the three strides the neck uses.
#[derive(Debug, Clone)]
pub struct BackboneFeatures {
    /// Stride 8, `[batch, c8, h / 8, w / 8]` (nominally 256 channels).
    pub stride8: Tensor<4>,
    /// Stride 16, `[batch, c16, h / 16, w / 16]` (nominally 512 channels).
    pub stride16: Tensor<4>,
    /// Stride 32, `[batch, c32, h / 32, w / 32]` (nominally 1024 channels).
    pub stride32: Tensor<4>,
}

/// A Darknet-53 stage: a stride-2 3x3 convolution, then residual blocks.
#[derive(Module, Debug)]
pub struct Darknet53Stage {
    /// The downsampling convolution.
    pub down: ConvBnLeaky,
    /// Residual blocks.
    pub blocks: Vec<Residual>,
}

/// YOLOv3's Darknet-53 (without its classifier): a 3x3 stem to 32 channels and five stages
/// to 64, 128, 256, 512, 1024 channels (nominal), strides 2 to 32.
#[derive(Module, Debug)]
pub struct Darknet53 {
    /// The 3x3 stem convolution.
    pub stem: ConvBnLeaky,
    /// Five stages.
    pub stages: Vec<Darknet53Stage>,
}

/// A Darknet-19 stage: a 3x3 convolution, then (1x1 halving, 3x3 restoring) pairs.
#[derive(Module, Debug)]
pub struct Darknet19Stage {
    /// The convolutions in order.
    pub convs: Vec<ConvBnLeaky>,
}

/// YOLOv2's Darknet-19 feature extractor: six stages to 32, 64, 128, 256, 512, 1024
/// channels (nominal), each but the first preceded by 2x2 max-pooling (strides 1 to 32).
#[derive(Module, Debug)]
pub struct Darknet19 {
    /// Six stages.
    pub stages: Vec<Darknet19Stage>,
    /// The 2x2 stride-2 max-pooling between stages.
    pub pool: MaxPool2d,
}

/// One of the two backbones.
// Built once per network and never moved in a hot loop, so the variants' size difference
// does not matter (and burn modules cannot be boxed).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Backbone {
    /// Darknet-53.
    Darknet53(Darknet53),
    /// Darknet-19.
    Darknet19(Darknet19),
}

impl Backbone {
    /// Builds the backbone for `in_channels` input channels. The configuration must be
    /// valid ([`crate::ModelConfig::validate`]); a depth list of the wrong length is cut
    /// or padded with the paper's values.
    pub fn new(cfg: &BackboneConfig, in_channels: usize, device: &Device) -> Self {
        let paper = cfg.kind.paper_depth();
        let depth = cfg.depth();
        let depth_of = |i: usize| depth.get(i).copied().unwrap_or(paper[i]);
        let nominal = cfg.kind.stage_channels();
        match cfg.kind {
            BackboneKind::Darknet53 => {
                let stem_c = cfg.channels(32);
                let stem = ConvBnLeakyConfig::new([in_channels, stem_c], 3).init(device);
                let mut c = stem_c;
                let stages = nominal
                    .iter()
                    .enumerate()
                    .map(|(i, &n)| {
                        let out = cfg.channels(n);
                        let hidden = cfg.channels(n / 2);
                        let down = ConvBnLeakyConfig::new([c, out], 3)
                            .with_stride(2)
                            .init(device);
                        c = out;
                        let blocks = (0..depth_of(i))
                            .map(|_| Residual::new(out, hidden, device))
                            .collect();
                        Darknet53Stage { down, blocks }
                    })
                    .collect();
                Self::Darknet53(Darknet53 { stem, stages })
            }
            BackboneKind::Darknet19 => {
                let mut c = in_channels;
                let stages = nominal
                    .iter()
                    .enumerate()
                    .map(|(i, &n)| {
                        let out = cfg.channels(n);
                        let hidden = cfg.channels(n / 2);
                        let mut convs = vec![ConvBnLeakyConfig::new([c, out], 3).init(device)];
                        for _ in 0..depth_of(i) {
                            convs.push(ConvBnLeakyConfig::new([out, hidden], 1).init(device));
                            convs.push(ConvBnLeakyConfig::new([hidden, out], 3).init(device));
                        }
                        c = out;
                        Darknet19Stage { convs }
                    })
                    .collect();
                Self::Darknet19(Darknet19 {
                    stages,
                    pool: MaxPool2dConfig::new([2, 2]).init(),
                })
            }
        }
    }

    /// Output channels at strides 8, 16 and 32.
    pub fn feature_channels(&self) -> [usize; 3] {
        let last = |convs: &[ConvBnLeaky]| convs.last().map_or(0, ConvBnLeaky::channels_out);
        match self {
            Self::Darknet53(n) => {
                let c = |i: usize| n.stages.get(i).map_or(0, |s| s.down.channels_out());
                [c(2), c(3), c(4)]
            }
            Self::Darknet19(n) => {
                let c = |i: usize| n.stages.get(i).map_or(0, |s| last(&s.convs));
                [c(3), c(4), c(5)]
            }
        }
    }

    /// Number of convolution layers.
    pub fn num_convs(&self) -> usize {
        match self {
            Self::Darknet53(n) => {
                1 + n
                    .stages
                    .iter()
                    .map(|s| 1 + 2 * s.blocks.len())
                    .sum::<usize>()
            }
            Self::Darknet19(n) => n.stages.iter().map(|s| s.convs.len()).sum(),
        }
    }

    /// # Shapes
    /// - `x`: `[batch, in_channels, h, w]`, `h` and `w` multiples of 32
    /// - output: features at strides 8, 16, 32 ([`BackboneFeatures`])
    pub fn forward(&self, x: Tensor<4>) -> BackboneFeatures {
        let mut outs = Vec::with_capacity(6);
        match self {
            // stages at strides 2, 4, 8, 16, 32
            Self::Darknet53(n) => {
                let mut x = n.stem.forward(x);
                for s in &n.stages {
                    x = s.down.forward(x);
                    for b in &s.blocks {
                        x = b.forward(x);
                    }
                    outs.push(x.clone());
                }
            }
            // stages at strides 1, 2, 4, 8, 16, 32
            Self::Darknet19(n) => {
                let mut x = x;
                for (i, s) in n.stages.iter().enumerate() {
                    if i > 0 {
                        x = max_pool(&n.pool, x);
                    }
                    for c in &s.convs {
                        x = c.forward(x);
                    }
                    outs.push(x.clone());
                }
            }
        }
        // the last three stages are at strides 8, 16 and 32
        let s32 = outs.pop();
        let s16 = outs.pop();
        let s8 = outs.pop();
        features(s8, s16, s32)
    }
}

/// Darknet-19's 2x2 stride-2 max-pooling as a reshape and two maxima: the same values as
/// burn's `max_pool2d` (the test below), 2.5 to 3 times faster on the flex backend
/// (15-23 ms against 6-7 ms for `[1, 64, 160, 160]`, which made pooling 9 % of the
/// Cornell network's forward pass). Other pooling shapes go to burn's kernel.
pub fn max_pool(pool: &MaxPool2d, x: Tensor<4>) -> Tensor<4> {
    let [b, c, h, w] = x.dims();
    let plain = pool.kernel_size == [2, 2]
        && pool.stride == [2, 2]
        && pool.dilation == [1, 1]
        && matches!(pool.padding, burn::nn::PaddingConfig2d::Valid)
        && h % 2 == 0
        && w % 2 == 0;
    if !plain {
        return pool.forward(x);
    }
    // NCHW memory read as [b c h/2, 2 (row in pair), w/2, 2 (column in pair)]
    x.reshape([b * c * h / 2, 2, w / 2, 2])
        .max_dim(3)
        .max_dim(1)
        .reshape([b, c, h / 2, w / 2])
}

fn features(
    s8: Option<Tensor<4>>,
    s16: Option<Tensor<4>>,
    s32: Option<Tensor<4>>,
) -> BackboneFeatures {
    match (s8, s16, s32) {
        (Some(stride8), Some(stride16), Some(stride32)) => BackboneFeatures {
            stride8,
            stride16,
            stride32,
        },
        // Both backbones always have at least three stages (fixed stage lists).
        _ => unreachable!("backbone stage lists have at least three stages"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reshaped_max_pool_equals_burns() {
        let dev = Device::flex();
        dev.seed(1);
        let pool = MaxPool2dConfig::new([2, 2]).init();
        for dims in [[1, 3, 8, 8], [2, 5, 32, 64], [1, 1, 2, 2]] {
            let x: Tensor<4> = Tensor::random(dims, burn::tensor::Distribution::Default, &dev);
            let a = pool.forward(x.clone()).into_data();
            let b = max_pool(&pool, x).into_data();
            assert_eq!(a, b, "{dims:?}");
        }
        // odd sizes fall back to burn's kernel
        let x: Tensor<4> = Tensor::ones([1, 1, 5, 4], &dev);
        assert_eq!(max_pool(&pool, x).dims(), [1, 1, 2, 2]);
    }

    /// burn's `num_params` counts every float tensor of the module: convolution weights
    /// and, per batch norm, gamma, beta, running mean and running variance.
    fn conv_bn(k: usize, cin: usize, cout: usize) -> usize {
        k * k * cin * cout + 4 * cout
    }

    #[test]
    fn full_darknet53_matches_the_published_layer_list() {
        // YOLOv3 (Redmon & Farhadi 2018, table 1): 3x3/32, then per stage a 3x3 stride-2
        // convolution and residual blocks (1x1 to c/2, 3x3 to c).
        let mut expected = conv_bn(3, 3, 32);
        let mut convs = 1;
        let mut conv_weights = 3 * 3 * 3 * 32;
        let mut bn_channels = 32;
        for (cin, c, blocks) in [
            (32, 64, 1),
            (64, 128, 2),
            (128, 256, 8),
            (256, 512, 8),
            (512, 1024, 4),
        ] {
            expected += conv_bn(3, cin, c);
            conv_weights += 9 * cin * c;
            bn_channels += c;
            convs += 1;
            for _ in 0..blocks {
                expected += conv_bn(1, c, c / 2) + conv_bn(3, c / 2, c);
                conv_weights += c * (c / 2) + 9 * (c / 2) * c;
                bn_channels += c / 2 + c;
                convs += 2;
            }
        }
        assert_eq!(convs, 52);
        assert_eq!(conv_weights, 40_549_216);
        assert_eq!(conv_weights + 2 * bn_channels, 40_584_928); // trainable parameters
        assert_eq!(expected, conv_weights + 4 * bn_channels);
        let net = Backbone::new(&BackboneConfig::default(), 3, &Device::flex());
        assert_eq!(net.num_convs(), 52);
        assert_eq!(net.num_params(), expected);
        assert_eq!(net.feature_channels(), [256, 512, 1024]);
    }

    #[test]
    fn full_darknet19_matches_the_published_layer_list() {
        // YOLOv2 (Redmon & Farhadi 2017, table 6) without the 1000-way 1x1 classifier.
        let stages: [&[(usize, usize, usize)]; 6] = [
            &[(3, 3, 32)],
            &[(3, 32, 64)],
            &[(3, 64, 128), (1, 128, 64), (3, 64, 128)],
            &[(3, 128, 256), (1, 256, 128), (3, 128, 256)],
            &[
                (3, 256, 512),
                (1, 512, 256),
                (3, 256, 512),
                (1, 512, 256),
                (3, 256, 512),
            ],
            &[
                (3, 512, 1024),
                (1, 1024, 512),
                (3, 512, 1024),
                (1, 1024, 512),
                (3, 512, 1024),
            ],
        ];
        let expected: usize = stages
            .iter()
            .flat_map(|s| s.iter())
            .map(|&(k, cin, cout)| conv_bn(k, cin, cout))
            .sum();
        let convs: usize = stages.iter().map(|s| s.len()).sum();
        assert_eq!(convs, 18);
        assert_eq!(expected, 19_802_976 + 4 * 7_200);
        let cfg = BackboneConfig {
            kind: BackboneKind::Darknet19,
            ..BackboneConfig::default()
        };
        let net = Backbone::new(&cfg, 3, &Device::flex());
        assert_eq!(net.num_convs(), 18);
        assert_eq!(net.num_params(), expected);
        // RGB-D adds one input channel to the first convolution only.
        let rgbd = Backbone::new(&cfg, 4, &Device::flex());
        assert_eq!(rgbd.num_params(), expected + 3 * 3 * 32);
    }

    #[test]
    fn tiny_variants_share_the_code_path() {
        let cfg = BackboneConfig {
            kind: BackboneKind::Darknet53,
            width_multiplier: 0.125,
            depth: Some(vec![1, 1, 1, 1, 1]),
        };
        let dev = Device::flex();
        let net = Backbone::new(&cfg, 3, &dev);
        assert_eq!(net.num_convs(), 1 + 5 * 3);
        assert_eq!(net.feature_channels(), [32, 64, 128]);
        let f = net.forward(Tensor::zeros([2, 3, 64, 64], &dev));
        assert_eq!(f.stride8.dims(), [2, 32, 8, 8]);
        assert_eq!(f.stride16.dims(), [2, 64, 4, 4]);
        assert_eq!(f.stride32.dims(), [2, 128, 2, 2]);
        let cfg = BackboneConfig {
            kind: BackboneKind::Darknet19,
            width_multiplier: 0.125,
            depth: Some(vec![0, 0, 0, 0, 1, 1]),
        };
        let net = Backbone::new(&cfg, 4, &dev);
        let f = net.forward(Tensor::zeros([1, 4, 64, 96], &dev));
        assert_eq!(f.stride8.dims(), [1, 32, 8, 12]);
        assert_eq!(f.stride32.dims(), [1, 128, 2, 3]);
    }
}
