//! The multi-task network: backbone, YOLOv3-style neck, OD + reasoning and GD heads.

use crate::ModelError;
use crate::backbone::{Backbone, BackboneFeatures, Darknet53Stage};
use crate::blocks::{
    ConvBnLeaky, ConvBnLeakyConfig, ConvSet, PredictionHead, PredictionHeadConfig, Residual,
};
use crate::config::{MAX_STRIDE, ModelConfig, UpsampleMode};
use burn::prelude::*;
use burn::tensor::module::interpolate;
use burn::tensor::ops::{InterpolateMode, InterpolateOptions};

/// Nominal neck widths at scales 1, 2, 3 (strides 32, 16, 8), as YOLOv3.
const NECK_WIDTHS: [usize; 3] = [512, 256, 128];

/// The neck: one [`ConvSet`] per scale; from scale 2 on, the previous scale's feature goes
/// through a 1x1 convolution, is upsampled x2 and concatenated with the backbone feature of
/// the finer stride before the set.
#[derive(Module, Debug)]
pub struct Neck {
    /// Convolution sets, scale 1 first.
    pub sets: Vec<ConvSet>,
    /// The 1x1 convolutions before each upsampling (one fewer than `sets`).
    pub laterals: Vec<ConvBnLeaky>,
    /// Upsampling interpolation.
    #[module(skip)]
    pub upsample: UpsampleMode,
}

impl Neck {
    /// A neck with `scales` (1 to 3) outputs over backbone features of `feature_channels`
    /// (strides 8, 16, 32).
    pub fn new(cfg: &ModelConfig, feature_channels: [usize; 3], device: &Device) -> Self {
        let scales = cfg.neck_scales().clamp(1, 3);
        let n = cfg.neck.convs_per_scale;
        let widths: Vec<usize> = NECK_WIDTHS
            .iter()
            .map(|&w| cfg.backbone.channels(w))
            .collect();
        // backbone channels at scale i: stride 32, 16, 8
        let lateral_in = [
            feature_channels[2],
            feature_channels[1],
            feature_channels[0],
        ];
        let mut sets = vec![ConvSet::new(lateral_in[0], widths[0], n, device)];
        let mut laterals = Vec::new();
        for i in 1..scales {
            laterals.push(ConvBnLeakyConfig::new([widths[i - 1], widths[i]], 1).init(device));
            sets.push(ConvSet::new(
                widths[i] + lateral_in[i],
                widths[i],
                n,
                device,
            ));
        }
        Self {
            sets,
            laterals,
            upsample: cfg.neck.upsample,
        }
    }

    /// Width (channels) of each scale's output.
    pub fn widths(&self) -> Vec<usize> {
        self.sets
            .iter()
            .map(|s| s.convs.last().map_or(0, ConvBnLeaky::channels_out))
            .collect()
    }

    /// # Shapes
    /// - `f`: backbone features for an `[batch, c, h, w]` input
    /// - output: one feature per scale, scale `s` (1-based) `[batch, width_s, h / stride_s,
    ///   w / stride_s]` with stride 32, 16, 8
    pub fn forward(&self, f: BackboneFeatures) -> Vec<Tensor<4>> {
        let lateral = [f.stride32, f.stride16, f.stride8];
        let mut outs: Vec<Tensor<4>> = Vec::with_capacity(self.sets.len());
        for (i, set) in self.sets.iter().enumerate() {
            let x = if i == 0 {
                lateral[0].clone()
            } else {
                let prev = outs[i - 1].clone();
                let up = self.upsample_x2(self.laterals[i - 1].forward(prev));
                Tensor::cat(vec![up, lateral[i].clone()], 1)
            };
            outs.push(set.forward(x));
        }
        outs
    }

    /// The x2 upsampling before concatenation, as configured (`neck.upsample`).
    pub fn upsample_x2(&self, x: Tensor<4>) -> Tensor<4> {
        match self.upsample {
            UpsampleMode::Bilinear => bilinear_x2_along(bilinear_x2_along(x, 3), 2),
            UpsampleMode::Nearest => {
                let [_, _, h, w] = x.dims();
                let options = InterpolateOptions::new(InterpolateMode::Nearest);
                interpolate(x, options.with_output_size([2 * h, 2 * w]))
            }
        }
    }
}

/// Bilinear x2 upsampling along dimension `axis` (2: height, 3: width) with half-pixel
/// centres (`align_corners = false`, edges clamped: PyTorch's, burn's and ONNX Resize
/// `linear` / `half_pixel`). Output sample `2i` is `0.75 x[i] + 0.25 x[i-1]`, sample
/// `2i+1` is `0.75 x[i] + 0.25 x[i+1]`, with `x[-1] = x[0]` and `x[n] = x[n-1]`.
///
/// Written with slices, sums and a reshape instead of burn's `interpolate`, because the
/// GPU backends (cubecl: wgpu, cuda) have no backward pass of bilinear interpolation; this
/// trains on every backend and gives the same values (`tests::bilinear_matches_interpolate`).
fn bilinear_x2_along(x: Tensor<4>, axis: usize) -> Tensor<4> {
    let dims = x.dims();
    let n = dims[axis];
    if n == 1 {
        return Tensor::cat(vec![x.clone(), x], axis);
    }
    let first = x.clone().narrow(axis, 0, 1);
    let last = x.clone().narrow(axis, n - 1, 1);
    let prev = Tensor::cat(vec![first, x.clone().narrow(axis, 0, n - 1)], axis);
    let next = Tensor::cat(vec![x.clone().narrow(axis, 1, n - 1), last], axis);
    let even = x.clone().mul_scalar(0.75) + prev.mul_scalar(0.25);
    let odd = x.mul_scalar(0.75) + next.mul_scalar(0.25);
    // [.., n, ..] twice -> [.., n, 2, ..] -> [.., 2n, ..]: even and odd interleaved
    let mut out = dims;
    out[axis] = 2 * n;
    Tensor::stack::<5>(vec![even, odd], axis + 1).reshape(out)
}

/// Raw network outputs (logits and offsets), one tensor per prediction scale.
///
/// OD scale `i` (scale `i + 1`, stride `32 >> i`): `[batch, A * V_od, H, W]` with `A` the
/// scale's anchors and, per anchor (anchor-major channels), the values of
/// [`AnchorLayout::od`]: `t_x, t_y, t_w, t_h, t_pr, class logits, FC logits, CC logits`.
///
/// GD scale `j` (the `j`-th entry of `gd.scales`): `[batch, A_g * V_gd, H, W]` with
/// `A_g = size anchors x orientations` (size-major) and the values of
/// [`AnchorLayout::gd`]: `t_x, t_y, t_w, t_h, t_theta, t_pr (graspability), class logits`.
///
/// [`AnchorLayout::od`]: crate::AnchorLayout::od
/// [`AnchorLayout::gd`]: crate::AnchorLayout::gd
#[derive(Debug, Clone)]
pub struct HeadOutputs {
    /// OD + reasoning outputs per scale (empty in GD-only mode).
    pub od: Vec<Tensor<4>>,
    /// GD outputs per GD scale.
    pub gd: Vec<Tensor<4>>,
}

/// The whole network of the paper (section III.C): a Darknet backbone, a YOLOv3-style neck
/// over up to three scales, and at each scale an OD + reasoning head and / or a GD head
/// (each its own 3x3 convolution and linear 1x1 output).
#[derive(Module, Debug)]
pub struct MultiTaskNet {
    /// Darknet-53 or Darknet-19.
    pub backbone: Backbone,
    /// Multi-scale neck.
    pub neck: Neck,
    /// OD + reasoning heads, scale 1 first.
    pub od_heads: Vec<PredictionHead>,
    /// GD heads, in the order of `gd.scales`.
    pub gd_heads: Vec<PredictionHead>,
    /// The configuration the network was built from.
    #[module(skip)]
    pub(crate) config: ModelConfig,
}

impl MultiTaskNet {
    /// Builds a freshly initialised network (burn's default initialisers; seed the device
    /// with `device.seed(s)` first for a reproducible start). Use an autodiff device
    /// (`device.autodiff()`) to train it.
    pub fn new(cfg: &ModelConfig, device: &Device) -> Result<Self, ModelError> {
        cfg.validate()?;
        let backbone = Backbone::new(&cfg.backbone, cfg.input.mode.channels(), device);
        let neck = Neck::new(cfg, backbone.feature_channels(), device);
        let widths = neck.widths();
        let od_heads = cfg
            .od_head()
            .map(|od| {
                od.anchors
                    .iter()
                    .enumerate()
                    .map(|(i, a)| {
                        PredictionHeadConfig::for_layout(widths[i], a.len(), &cfg.od_layout())
                            .init(device)
                    })
                    .collect()
            })
            .unwrap_or_default();
        let per_size = cfg.gd.orientations_deg.len();
        let gd_heads = cfg
            .gd
            .scales
            .iter()
            .zip(&cfg.gd.size_anchors)
            .map(|(&s, sizes)| {
                PredictionHeadConfig::for_layout(
                    widths[s - 1],
                    sizes.len() * per_size,
                    &cfg.gd_layout(),
                )
                .init(device)
            })
            .collect();
        Ok(Self {
            backbone,
            neck,
            od_heads,
            gd_heads,
            config: cfg.clone(),
        })
    }

    /// The configuration the network was built from.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The network for inference with every batch norm folded into its convolution
    /// ([`ConvBnLeaky::fold_batch_norm`]): the same outputs in eval mode to float rounding.
    /// On burn-flex 0.22 it measured no faster (`mtgrasp bench` times both), so inference
    /// does not use it. A folded network cannot be trained or
    /// saved ([`MultiTaskNet::save`] refuses it); load the weights file again for that.
    pub fn fold_batch_norm(self) -> Self {
        let fold = ConvBnLeaky::fold_batch_norm;
        let backbone = match self.backbone {
            Backbone::Darknet53(mut n) => {
                n.stem = fold(n.stem);
                n.stages = n
                    .stages
                    .into_iter()
                    .map(|s| Darknet53Stage {
                        down: fold(s.down),
                        blocks: s
                            .blocks
                            .into_iter()
                            .map(|r| Residual {
                                reduce: fold(r.reduce),
                                expand: fold(r.expand),
                            })
                            .collect(),
                    })
                    .collect();
                Backbone::Darknet53(n)
            }
            Backbone::Darknet19(mut n) => {
                for s in &mut n.stages {
                    s.convs = s.convs.drain(..).map(fold).collect();
                }
                Backbone::Darknet19(n)
            }
        };
        let mut neck = self.neck;
        for set in &mut neck.sets {
            set.convs = set.convs.drain(..).map(fold).collect();
        }
        neck.laterals = neck.laterals.into_iter().map(fold).collect();
        let heads = |hs: Vec<PredictionHead>| -> Vec<PredictionHead> {
            hs.into_iter()
                .map(|h| PredictionHead {
                    feature: fold(h.feature),
                    output: h.output,
                })
                .collect()
        };
        Self {
            backbone,
            neck,
            od_heads: heads(self.od_heads),
            gd_heads: heads(self.gd_heads),
            config: self.config,
        }
    }

    /// Whether any batch norm of the network has been folded ([`MultiTaskNet::fold_batch_norm`]).
    pub fn has_folded_batch_norm(&self) -> bool {
        let mut blocks: Vec<&ConvBnLeaky> = Vec::new();
        match &self.backbone {
            Backbone::Darknet53(n) => {
                blocks.push(&n.stem);
                for s in &n.stages {
                    blocks.push(&s.down);
                    for r in &s.blocks {
                        blocks.extend([&r.reduce, &r.expand]);
                    }
                }
            }
            Backbone::Darknet19(n) => blocks.extend(n.stages.iter().flat_map(|s| &s.convs)),
        }
        blocks.extend(self.neck.sets.iter().flat_map(|s| &s.convs));
        blocks.extend(&self.neck.laterals);
        blocks.extend(
            self.od_heads
                .iter()
                .chain(&self.gd_heads)
                .map(|h| &h.feature),
        );
        blocks.iter().any(|b| b.is_folded())
    }

    /// Runs the network.
    ///
    /// # Shapes
    /// - `x`: `[batch, channels, h, w]` with `channels` = [`crate::InputMode::channels`]
    ///   and `h`, `w` positive multiples of 32 (normally `input.size`; the network is fully
    ///   convolutional)
    /// - output: [`HeadOutputs`], scale with stride `s` at `[h / s, w / s]`
    ///
    /// Errors (instead of panicking inside burn) on a wrong number of channels or a size that
    /// is not a multiple of 32.
    pub fn forward(&self, x: Tensor<4>) -> Result<HeadOutputs, ModelError> {
        let [b, c, h, w] = x.dims();
        let want = self.config.input.mode.channels();
        if c != want {
            return Err(ModelError::Input(format!(
                "the network takes {want} channels ({:?}), got a tensor with {c}",
                self.config.input.mode
            )));
        }
        if b == 0
            || h == 0
            || w == 0
            || !h.is_multiple_of(MAX_STRIDE)
            || !w.is_multiple_of(MAX_STRIDE)
        {
            return Err(ModelError::Input(format!(
                "input must be [batch >= 1, {want}, h, w] with h, w positive multiples of \
                 {MAX_STRIDE}; got [{b}, {c}, {h}, {w}]"
            )));
        }
        let feats = self.neck.forward(self.backbone.forward(x));
        let od = self
            .od_heads
            .iter()
            .zip(&feats)
            .map(|(head, f)| head.forward(f.clone()))
            .collect();
        let gd = self
            .gd_heads
            .iter()
            .zip(&self.config.gd.scales)
            .map(|(head, &s)| head.forward(feats[s - 1].clone()))
            .collect();
        Ok(HeadOutputs { od, gd })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::InputMode;

    fn shapes(cfg: &ModelConfig, size: usize) -> (Vec<[usize; 4]>, Vec<[usize; 4]>) {
        let dev = Device::flex();
        let net = MultiTaskNet::new(cfg, &dev).unwrap();
        let c = cfg.input.mode.channels();
        let out = net
            .forward(Tensor::zeros([1, c, size, size], &dev))
            .unwrap();
        (
            out.od.iter().map(|t| t.dims()).collect(),
            out.gd.iter().map(|t| t.dims()).collect(),
        )
    }

    #[test]
    fn bilinear_matches_interpolate() {
        let dev = Device::flex();
        for (h, w) in [(1, 1), (1, 3), (2, 2), (3, 5), (7, 4)] {
            let n = 2 * 3 * h * w;
            let v: Vec<f32> = (0..n)
                .map(|i| ((i * 37) % 101) as f32 / 10.0 - 5.0)
                .collect();
            let x = Tensor::<4>::from_data(TensorData::new(v, [2, 3, h, w]), &dev);
            let options = InterpolateOptions::new(InterpolateMode::Bilinear)
                .with_align_corners(false)
                .with_output_size([2 * h, 2 * w]);
            let want = interpolate(x.clone(), options)
                .into_data()
                .try_to_vec::<f32>()
                .unwrap();
            let got = bilinear_x2_along(bilinear_x2_along(x, 3), 2);
            assert_eq!(got.dims(), [2, 3, 2 * h, 2 * w]);
            let got = got.into_data().try_to_vec::<f32>().unwrap();
            for (a, b) in got.iter().zip(&want) {
                assert!((a - b).abs() <= 1e-5, "{h}x{w}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn paper_vmrd_heads_at_a_small_input() {
        // the full Darknet-53 network; 96x96 instead of 608 to keep the test fast.
        let (od, gd) = shapes(&ModelConfig::vmrd_paper(), 96);
        assert_eq!(od, vec![[1, 300, 3, 3], [1, 300, 6, 6], [1, 300, 12, 12]]);
        assert_eq!(gd, vec![[1, 148, 3, 3], [1, 148, 6, 6]]);
    }

    #[test]
    fn paper_cornell_heads() {
        let (od, gd) = shapes(&ModelConfig::cornell_paper(), 64);
        assert!(od.is_empty());
        assert_eq!(gd, vec![[1, 24, 2, 2], [1, 24, 4, 4]]);
    }

    /// Largest `|a - b| / max(1, |b|)` over two networks' outputs for the same input.
    fn max_relative_difference(a: &HeadOutputs, b: &HeadOutputs) -> f32 {
        let flat = |o: &HeadOutputs| -> Vec<Vec<f32>> {
            o.od.iter()
                .chain(&o.gd)
                .map(|t| t.clone().into_data().try_to_vec::<f32>().unwrap())
                .collect()
        };
        let (a, b) = (flat(a), flat(b));
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(&b)
            .flat_map(|(x, y)| {
                assert_eq!(x.len(), y.len());
                x.iter()
                    .zip(y)
                    .map(|(p, q)| (p - q).abs() / q.abs().max(1.0))
            })
            .fold(0.0, f32::max)
    }

    #[test]
    fn folding_batch_norm_keeps_the_outputs_and_is_refused_by_save() {
        let dev = Device::flex();
        for (cfg, c) in [
            (ModelConfig::tiny_vmrd(64, &["a", "b"]), 3),
            (ModelConfig::tiny_cornell(64, InputMode::Rgd), 3),
        ] {
            dev.seed(11);
            // spread batch-norm statistics (a fresh net's are the identity, which dropping
            // the batch norm without folding it would also keep)
            let net = crate::testing::randomise_rank1(MultiTaskNet::new(&cfg, &dev).unwrap(), 12);
            assert!(!net.has_folded_batch_norm());
            let x = Tensor::<4>::random(
                [2, c, 64, 64],
                burn::tensor::Distribution::Uniform(-1.0, 1.0),
                &dev,
            );
            let plain = net.forward(x.clone()).unwrap();
            let folded = net.clone().fold_batch_norm();
            assert!(folded.has_folded_batch_norm());
            let d = max_relative_difference(&folded.forward(x.clone()).unwrap(), &plain);
            assert!(d < 1e-5, "{:?}: folded differs by {d}", cfg.backbone.kind);
            // folding twice is folding once
            let twice = folded.clone().fold_batch_norm();
            assert_eq!(
                max_relative_difference(&twice.forward(x).unwrap(), &plain),
                d
            );
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("folded.safetensors");
            let e = folded.save(&path).unwrap_err().to_string();
            assert!(
                e.contains("folded") && e.contains("folded.safetensors"),
                "{e}"
            );
            assert!(!path.exists());
        }
    }

    #[test]
    fn tiny_and_ablation_heads() {
        let mut cfg = ModelConfig::tiny_vmrd(64, &["a", "b", "c"]);
        cfg.gd.scales = vec![1, 2, 3];
        cfg.gd.size_anchors.push(vec![[33.0, 33.0], [20.0, 60.0]]);
        cfg.neck.upsample = UpsampleMode::Nearest;
        // C = 3: OD 4 + 1 + 3 + 4 + 4 = 16 values, GD 4 + 1 + 1 + 3 = 9 values
        let (od, gd) = shapes(&cfg, 64);
        assert_eq!(od, vec![[1, 48, 2, 2], [1, 48, 4, 4], [1, 48, 8, 8]]);
        assert_eq!(gd, vec![[1, 36, 2, 2], [1, 36, 4, 4], [1, 72, 8, 8]]);
        let (od, gd) = shapes(&ModelConfig::tiny_cornell(96, InputMode::Rgbd), 96);
        assert!(od.is_empty());
        assert_eq!(gd, vec![[1, 24, 3, 3], [1, 24, 6, 6]]);
        // GD-only with a single scale needs only one neck scale
        let mut cfg = ModelConfig::tiny_cornell(64, InputMode::Rgb);
        cfg.gd.scales = vec![1];
        cfg.gd.size_anchors.truncate(1);
        let net = MultiTaskNet::new(&cfg, &Device::flex()).unwrap();
        assert_eq!(net.neck.sets.len(), 1);
        let (_, gd) = shapes(&cfg, 64);
        assert_eq!(gd, vec![[1, 24, 2, 2]]);
    }

    #[test]
    fn wrong_inputs_are_errors_not_panics() {
        let dev = Device::flex();
        let cfg = ModelConfig::tiny_cornell(64, InputMode::Rgd);
        let net = MultiTaskNet::new(&cfg, &dev).unwrap();
        let e = net
            .forward(Tensor::zeros([1, 4, 64, 64], &dev))
            .unwrap_err();
        assert!(e.to_string().contains("takes 3 channels"), "{e}");
        let e = net
            .forward(Tensor::zeros([1, 3, 60, 64], &dev))
            .unwrap_err();
        assert!(e.to_string().contains("multiples of 32"), "{e}");
        let mut bad = cfg.clone();
        bad.input.size = 100;
        assert!(MultiTaskNet::new(&bad, &dev).is_err());
    }
}
