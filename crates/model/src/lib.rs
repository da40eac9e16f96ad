//! The paper's single multi-task network (SPEC section 2) in burn, and its training
//! arithmetic: backbones, neck and heads, input preparation, target assignment, loss,
//! decoding into [`mtgrasp_detections`] detections, and weights files.
//!
//! It leaves the training loop (optimiser, schedule, checkpoints with optimiser state,
//! logs) to `mtgrasp-train`, post-processing (NMS, pairing, relations) to `mtgrasp-scene`
//! and metrics to `mtgrasp-eval`.
//!
//! # Use
//!
//! ```no_run
//! use mtgrasp_model::*;
//! # fn main() -> Result<(), ModelError> {
//! let cfg = ModelConfig::vmrd_paper();
//! let device = device_from_name("flex")?.autodiff(); // training device
//! let net = MultiTaskNet::new(&cfg, &device)?;
//! # let (images, labels): (Vec<Vec<f32>>, Vec<Labels>) = (vec![], vec![]);
//! let x = stack_inputs(&images, &cfg, &device)?; // prepare_chw per image
//! let targets = build_targets(&labels, &cfg, &device)?; // Labels::from_sample per image
//! let out = net.forward(x)?;
//! let terms = loss(&out, &targets, &LossConfig::default())?;
//! let grads = terms.total.backward(); // then an optimiser step
//! // inference
//! let eval = net.valid();
//! # let rgb = image::RgbImage::new(1, 1);
//! let (x, transform) = prepare_input(&rgb, None, &cfg, &Device::flex())?;
//! let dets = decode(&eval.forward(x)?, &cfg, 0.005)?[0].to_image(&transform);
//! # Ok(()) }
//! ```
//!
//! # The network
//!
//! - **Backbones** ([`Backbone`]): Darknet-53 (YOLOv3's 52 convolutions) and Darknet-19
//!   (YOLOv2's 18 feature convolutions), conv + batch norm + leaky ReLU 0.1, built from
//!   [`BackboneConfig`] (kind, width multiplier, blocks per stage) so the paper's networks
//!   and tiny CPU variants share one code path.
//! - **Neck** ([`Neck`]): YOLOv3's — a 5-convolution set at stride 32, then 1x1, x2
//!   upsampling (bilinear by default, as the paper; nearest as an option) and
//!   concatenation with the backbone's stride-16 and stride-8 features.
//! - **Heads** ([`PredictionHead`]): at each scale, OD + reasoning and GD each have their
//!   own 3x3 convolution and linear 1x1 output (the paper's figure is not available; this
//!   is YOLOv3's head duplicated per task). OD at strides 32, 16, 8 with 3 anchors of
//!   `4 + 1 + C + (C + 1) + (C + 1)` values (300 channels for C = 31); GD at the
//!   configured scales (`{1, 2}` = strides 32, 16 by default) with 1 size anchor x 4
//!   orientation anchors of `4 + 1 + 1 + C` values (148 channels). Output layouts:
//!   [`HeadOutputs`], channel by channel: [`AnchorLayout`].
//! - **Presets**: [`ModelConfig::vmrd_paper`], [`ModelConfig::vmrd_paper_gd3`],
//!   [`ModelConfig::cornell_paper`], [`ModelConfig::tiny_vmrd`],
//!   [`ModelConfig::tiny_cornell`].
//!
//! # Decisions (where the paper and SPEC leave a choice)
//!
//! - GD-only mode (Cornell) has no classes at all: `classes` empty, no GD class logits
//!   (6 values per GD anchor) and [`mtgrasp_detections::GraspDet::class_probs`] empty.
//! - Input normalisation: colour / 255; depth = (metres - median valid depth of the
//!   visible part), clipped to +-1 m (GG-CNN's rule, median for mean; the clip is
//!   `input.depth_clip_m`), invalid depth 0; letterbox padding grey
//!   (see [`input`]). Anchors are given at 608 and scaled by `input.size / 608`.
//! - Cornell crop: a 360x360 square centred on the labelled positives' centres (moved
//!   inside the image) at training time, the image centre at prediction time.
//! - Target assignment, collisions (fall back to the next-ranked free anchor, else drop
//!   and count), the angle offset wrapped into [-pi/2, pi/2): see [`targets`].
//! - Loss: YOLOv3's box parametrisation (`sigmoid(t_xy)` vs cell offset, `t_wh` vs log
//!   size ratio); objectness via softplus of logits (exact, no log clamping); every term a
//!   mean over its positives / negatives with `lambda_n = 100` on the negatives' mean
//!   (the PyTorch YOLOv3 convention the paper's value comes from); optional YOLOv3 ignore
//!   rule off by default. See [`mod@loss`].
//! - Output bias of objectness / graspability starts at `logit(0.01)`
//!   ([`blocks::PRIOR_PROBABILITY`]).
//! - Decoding works in f64 and wraps angles into [-pi/2, pi/2); detections are mapped back
//!   to the image by [`InputTransform`] (boxes not clipped).
//! - Weights: safetensors with the JSON configuration in the metadata; loading refuses
//!   another configuration or mismatched tensors by name (see [`weights`]).

pub mod backbone;
pub mod blocks;
pub mod config;
pub mod decode;
mod device;
mod error;
pub mod foreground;
pub mod gemm_conv;
pub mod input;
pub mod labels;
pub mod layer_walk;
pub mod layout;
pub mod loss;
pub mod net;
pub mod targets;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod weights;

pub use backbone::{Backbone, BackboneFeatures};
pub use blocks::{
    ConvBnLeaky, ConvBnLeakyConfig, ConvSet, PredictionHead, PredictionHeadConfig, Residual,
};
pub use config::{
    BackboneConfig, BackboneKind, ClassActivation, GdHeadConfig, InputConfig, InputMode,
    ModelConfig, NeckConfig, OdHeadConfig, ResizeMode, UpsampleMode,
};
pub use decode::{Detections, decode};
pub use device::{WGPU_COMPILED_IN, WgpuAdapter, device_from_name};
pub use error::ModelError;
pub use input::{InputTransform, colour_image, prepare_chw, prepare_input, stack_inputs};
pub use labels::{GraspLabel, Labels, ObjectLabel};
pub use layout::AnchorLayout;
pub use loss::{ClassLoss, LossConfig, LossNormalization, LossTerms, LossValues, loss};
pub use net::{HeadOutputs, MultiTaskNet, Neck};
pub use targets::{Assignment, HeadKind, Targets, build_targets, ideal_outputs};
pub use weights::{WeightsInfo, parse_weights_info, read_weights_info};

/// burn's device, tensor and module types, re-exported so that users of this crate need no
/// direct burn dependency for the basics (`Module` brings `valid()`, `num_params()`, ...).
pub use burn::prelude::{Device, Module, Tensor};
