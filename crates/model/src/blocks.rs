//! Darknet building blocks: convolution + batch norm + leaky ReLU, the residual block, the
//! YOLOv3 convolution set and the linear prediction convolution.

use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, PaddingConfig2d};
use burn::prelude::*;
use burn::tensor::activation::leaky_relu;

/// Configuration of a [`ConvBnLeaky`] block.
#[derive(Config, Debug)]
pub struct ConvBnLeakyConfig {
    /// `[channels_in, channels_out]`.
    pub channels: [usize; 2],
    /// Side of the square kernel (odd: 1 or 3 in Darknet).
    pub kernel_size: usize,
    /// Stride in both directions.
    #[config(default = 1)]
    pub stride: usize,
    /// Slope of the leaky ReLU for negative inputs (Darknet: 0.1).
    #[config(default = 0.1)]
    pub negative_slope: f64,
}

impl ConvBnLeakyConfig {
    /// Builds the block: a bias-free convolution with `kernel_size / 2` zero padding on
    /// every side (so a stride-1 block keeps the spatial size and a stride-2 block halves an
    /// even one), batch norm, leaky ReLU.
    pub fn init(&self, device: &Device) -> ConvBnLeaky {
        let p = self.kernel_size / 2;
        let conv = Conv2dConfig::new(self.channels, [self.kernel_size, self.kernel_size])
            .with_stride([self.stride, self.stride])
            .with_padding(PaddingConfig2d::Explicit(p, p, p, p))
            .with_bias(false)
            .init(device);
        ConvBnLeaky {
            conv,
            bn: Some(BatchNormConfig::new(self.channels[1]).init(device)),
            negative_slope: self.negative_slope,
        }
    }
}

/// Darknet's basic layer: convolution (no bias) + batch norm + leaky ReLU.
///
/// Parameters: `k * k * c_in * c_out` convolution weights and, in batch norm, `gamma` and
/// `beta` (trained) plus the running mean and variance (`4 * c_out` values, all counted by
/// burn's `num_params`).
///
/// For inference the batch norm can be folded into the convolution
/// ([`ConvBnLeaky::fold_batch_norm`]): `bn` is then `None` and the convolution carries a
/// bias. A folded block computes the same function in eval mode, but it cannot be trained
/// and its tensors (`conv.bias`, no `bn.*`) are not those of a weights file.
#[derive(Module, Debug)]
pub struct ConvBnLeaky {
    /// Convolution, weight `[c_out, c_in, k, k]`; bias-free unless the batch norm has been
    /// folded into it.
    pub conv: Conv2d,
    /// Batch normalisation over `c_out` channels; `None` once folded into `conv`.
    pub bn: Option<BatchNorm>,
    /// Leaky ReLU slope.
    pub negative_slope: f64,
}

impl ConvBnLeaky {
    /// # Shapes
    /// - `x`: `[batch, c_in, h, w]`
    /// - output: `[batch, c_out, h / stride, w / stride]` (for even `h`, `w`)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = crate::gemm_conv::conv2d_forward(&self.conv, x);
        let y = match &self.bn {
            Some(bn) => bn.forward(y),
            None => y,
        };
        leaky_relu(y, self.negative_slope)
    }

    /// The same block in eval mode with its batch norm folded into the convolution:
    /// `w' = w * s`, `b' = (b - mean) * s + beta` per output channel, where
    /// `s = gamma / sqrt(var + eps)` and `b` is the convolution's bias (zero in Darknet).
    /// It agrees with the unfolded block to float rounding and skips the batch norm's
    /// passes over the activation (burn-flex then adds the bias after the convolution). A
    /// block already folded is returned as is.
    pub fn fold_batch_norm(self) -> Self {
        let Some(bn) = self.bn else {
            return self;
        };
        let [c_out, ..] = self.conv.weight.dims();
        let scale = bn.gamma.val() / (bn.running_var.value() + bn.epsilon).sqrt();
        let bias = match &self.conv.bias {
            Some(b) => b.val(),
            None => Tensor::zeros([c_out], &scale.device()),
        };
        let shift = (bias - bn.running_mean.value()) * scale.clone() + bn.beta.val();
        let weight = self.conv.weight.val() * scale.reshape([c_out as i32, 1, 1, 1]);
        let mut conv = self.conv;
        conv.weight = Param::from_tensor(weight);
        conv.bias = Some(Param::from_tensor(shift));
        ConvBnLeaky {
            conv,
            bn: None,
            negative_slope: self.negative_slope,
        }
    }

    /// Whether the batch norm has been folded into the convolution.
    pub fn is_folded(&self) -> bool {
        self.bn.is_none()
    }

    /// Output channels.
    pub fn channels_out(&self) -> usize {
        self.conv.weight.dims()[0]
    }
}

/// Darknet-53's residual block: 1x1 to `c / 2`, 3x3 back to `c`, added to the input.
#[derive(Module, Debug)]
pub struct Residual {
    /// The 1x1 halving convolution.
    pub reduce: ConvBnLeaky,
    /// The 3x3 restoring convolution.
    pub expand: ConvBnLeaky,
}

impl Residual {
    /// A block on `channels` channels (`hidden` in the middle, `channels / 2` nominally).
    pub fn new(channels: usize, hidden: usize, device: &Device) -> Self {
        Self {
            reduce: ConvBnLeakyConfig::new([channels, hidden], 1).init(device),
            expand: ConvBnLeakyConfig::new([hidden, channels], 3).init(device),
        }
    }

    /// # Shapes
    /// - `x`, output: `[batch, c, h, w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let y = self.expand.forward(self.reduce.forward(x.clone()));
        x + y
    }
}

/// YOLOv3's convolution set before each prediction scale: `n` (odd) convolutions
/// alternating 1x1 to `width` and 3x3 to `2 * width`, starting and ending with a 1x1.
#[derive(Module, Debug)]
pub struct ConvSet {
    /// The convolutions in order.
    pub convs: Vec<ConvBnLeaky>,
}

impl ConvSet {
    /// A set from `channels_in` to `width` channels with `n` convolutions (`n` odd).
    pub fn new(channels_in: usize, width: usize, n: usize, device: &Device) -> Self {
        let mut convs = Vec::with_capacity(n);
        let mut c = channels_in;
        for i in 0..n {
            let (out, k) = if i % 2 == 0 {
                (width, 1)
            } else {
                (2 * width, 3)
            };
            convs.push(ConvBnLeakyConfig::new([c, out], k).init(device));
            c = out;
        }
        Self { convs }
    }

    /// # Shapes
    /// - `x`: `[batch, channels_in, h, w]`
    /// - output: `[batch, width, h, w]`
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.convs.iter().fold(x, |x, c| c.forward(x))
    }
}

/// A prediction head at one scale: a 3x3 [`ConvBnLeaky`] to `2 * width` channels, then a
/// linear 1x1 convolution with bias to `anchors * values` channels.
#[derive(Module, Debug)]
pub struct PredictionHead {
    /// The 3x3 feature convolution.
    pub feature: ConvBnLeaky,
    /// The linear output convolution, weight `[anchors * values, 2 * width, 1, 1]`.
    pub output: Conv2d,
}

/// Configuration of a [`PredictionHead`].
#[derive(Config, Debug)]
pub struct PredictionHeadConfig {
    /// Channels of the feature map the head reads (the neck's width at its scale).
    pub width: usize,
    /// Anchors predicted in each cell.
    pub anchors: usize,
    /// Values per anchor ([`crate::AnchorLayout::values`]).
    pub values: usize,
    /// The channel of each anchor (below `values`) whose output bias starts at the prior
    /// logit: objectness or graspability ([`crate::AnchorLayout::score`]).
    pub prior_channel: usize,
    /// The probability that channel starts at everywhere (the bias is `ln(p / (1 - p))`).
    #[config(default = "PRIOR_PROBABILITY")]
    pub prior_probability: f64,
}

impl PredictionHeadConfig {
    /// A head for every anchor of `layout` (its values and score channel).
    pub fn for_layout(width: usize, anchors: usize, layout: &crate::AnchorLayout) -> Self {
        Self::new(width, anchors, layout.values, layout.score)
    }

    /// Builds the head: a 3x3 [`ConvBnLeaky`] from `width` to `2 * width` channels and a
    /// linear 1x1 convolution with bias to `anchors * values` channels. The output bias
    /// starts at 0 except at `prior_channel` of each anchor, which starts at the prior
    /// logit so that the first predictions are confidently negative (RetinaNet's prior).
    pub fn init(&self, device: &Device) -> PredictionHead {
        let (width, anchors, values) = (self.width, self.anchors, self.values);
        let feature = ConvBnLeakyConfig::new([width, 2 * width], 3).init(device);
        let mut output = Conv2dConfig::new([2 * width, anchors * values], [1, 1])
            .with_bias(true)
            .init(device);
        let p = self.prior_probability;
        let prior_logit = (p / (1.0 - p)).ln() as f32;
        let bias: Vec<f32> = (0..anchors * values)
            .map(|i| {
                if i % values == self.prior_channel {
                    prior_logit
                } else {
                    0.0
                }
            })
            .collect();
        output.bias = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(bias, [anchors * values]),
            device,
        )));
        PredictionHead { feature, output }
    }
}

impl PredictionHead {
    /// # Shapes
    /// - `x`: `[batch, width, h, w]`
    /// - output: `[batch, anchors * values, h, w]`, anchor-major (anchor `a`'s values are
    ///   channels `a * values .. (a + 1) * values`)
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        crate::gemm_conv::conv2d_forward(&self.output, self.feature.forward(x))
    }
}

/// Initial objectness / graspability probability everywhere (the output bias is
/// `ln(p / (1 - p))`): 0.01, so that the `lambda_n`-weighted negative term does not swamp
/// the first steps.
pub const PRIOR_PROBABILITY: f64 = 0.01;
