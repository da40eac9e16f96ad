//! The network's configuration: backbone, input, neck, heads and anchors, with the paper's
//! presets and small CPU-trainable variants.
//!
//! Everything here is plain data (serde, TOML-friendly: `#[serde(default)]` on every
//! section so a file states only what differs from the defaults). [`ModelConfig::validate`]
//! checks a configuration before a network is built from it, and the derived quantities the
//! rest of the crate needs (channel widths, strides, anchors in network pixels, values per
//! anchor) are computed here, in one place.

use crate::ModelError;
use crate::layout::AnchorLayout;
use serde::{Deserialize, Serialize};

/// The largest stride of every backbone: input sizes must be a multiple of it.
pub const MAX_STRIDE: usize = 32;

/// Stride of prediction scale `s` (1-based, as the paper: scale 1 = x1 = stride 32,
/// scale 2 = x2 = stride 16, scale 3 = x4 = stride 8).
pub fn scale_stride(scale: usize) -> usize {
    MAX_STRIDE >> (scale.saturating_sub(1)).min(5)
}

/// Which Darknet backbone extracts the features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackboneKind {
    /// YOLOv3's Darknet-53: a stem convolution and 5 stages, each a stride-2 3x3
    /// convolution followed by residual blocks (1x1 halving, 3x3 restoring); 1, 2, 8, 8, 4
    /// blocks in the published network (52 convolutions).
    Darknet53,
    /// YOLOv2's Darknet-19 feature extractor: 6 stages separated by 2x2 max-pooling, each a
    /// 3x3 convolution followed by (1x1 halving, 3x3 restoring) pairs; 0, 0, 1, 1, 2, 2
    /// pairs in the published network (18 convolutions; the 1000-way classifier convolution
    /// that makes it "19" is not part of the feature extractor).
    Darknet19,
}

impl BackboneKind {
    /// The published depth: residual blocks (Darknet-53) or (1x1, 3x3) pairs (Darknet-19)
    /// per stage.
    pub fn paper_depth(self) -> Vec<usize> {
        match self {
            Self::Darknet53 => vec![1, 2, 8, 8, 4],
            Self::Darknet19 => vec![0, 0, 1, 1, 2, 2],
        }
    }

    /// Nominal (width multiplier 1) output channels of each stage.
    pub fn stage_channels(self) -> Vec<usize> {
        match self {
            Self::Darknet53 => vec![64, 128, 256, 512, 1024],
            Self::Darknet19 => vec![32, 64, 128, 256, 512, 1024],
        }
    }
}

/// Backbone shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackboneConfig {
    /// Darknet-53 (VMRD) or Darknet-19 (Cornell). Default Darknet-53.
    pub kind: BackboneKind,
    /// Channel multiplier applied to every convolution of the backbone and neck: a nominal
    /// `c` channels becomes `max(8, round(c * m / 8) * 8)`. Default 1 (the paper).
    pub width_multiplier: f64,
    /// Blocks per stage ([`BackboneKind::paper_depth`] when `None`, the default): residual
    /// blocks for Darknet-53 (5 stages), (1x1, 3x3) pairs for Darknet-19 (6 stages).
    pub depth: Option<Vec<usize>>,
}

impl Default for BackboneConfig {
    fn default() -> Self {
        Self {
            kind: BackboneKind::Darknet53,
            width_multiplier: 1.0,
            depth: None,
        }
    }
}

impl BackboneConfig {
    /// The depth in use (the configured one or the paper's).
    pub fn depth(&self) -> Vec<usize> {
        self.depth
            .clone()
            .unwrap_or_else(|| self.kind.paper_depth())
    }

    /// Channels after scaling a nominal count by the width multiplier (multiple of 8,
    /// at least 8).
    pub fn channels(&self, nominal: usize) -> usize {
        let c = (nominal as f64 * self.width_multiplier / 8.0).round() as usize * 8;
        c.max(8)
    }
}

/// Which images the network sees and how they are laid out in its input channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputMode {
    /// Colour only: `[R, G, B]`.
    Rgb,
    /// Colour and depth: `[R, G, B, D]`.
    Rgbd,
    /// The paper's Cornell input: depth in place of blue, `[R, G, D]`.
    Rgd,
}

impl InputMode {
    /// Number of input channels.
    pub fn channels(self) -> usize {
        match self {
            Self::Rgb | Self::Rgd => 3,
            Self::Rgbd => 4,
        }
    }

    /// Whether a depth image is required.
    pub fn needs_depth(self) -> bool {
        !matches!(self, Self::Rgb)
    }
}

/// How an image of any size is brought to the square network input.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ResizeMode {
    /// Scale the whole image to fit, keeping its aspect ratio, and pad the rest (grey
    /// colour, median depth). Used for VMRD.
    Letterbox,
    /// Cut a `crop_size` x `crop_size` square (pixels of the original image) and scale it to
    /// the input size. During training the crop is centred on the labelled grasps (the
    /// paper's Cornell protocol: 360x360); at prediction time, on the image centre.
    Crop {
        /// Side of the square cut from the image, pixels. Default 360.
        crop_size: u32,
    },
}

/// Network input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputConfig {
    /// Side of the square input, pixels; a multiple of 32. Default 608.
    pub size: usize,
    /// Channel layout. Default RGB.
    pub mode: InputMode,
    /// Depth normalisation: the depth in metres minus the median valid depth of the part
    /// of the image the network sees, divided by this and clipped to `[-1, 1]`. Default
    /// 1 m: GG-CNN's normalisation (depth minus its mean, clipped to +-1 m), which keeps
    /// the table's slope in Cornell's oblique views unsaturated; use a smaller value to
    /// spread the few centimetres of a top-down pile over the range.
    pub depth_clip_m: f64,
    /// Resizing policy. Default letterbox.
    pub resize: ResizeMode,
}

impl Default for InputConfig {
    fn default() -> Self {
        Self {
            size: 608,
            mode: InputMode::Rgb,
            depth_clip_m: 1.0,
            resize: ResizeMode::Letterbox,
        }
    }
}

/// How the x2 upsampling between scales interpolates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UpsampleMode {
    /// Bilinear, half-pixel centres (the paper).
    Bilinear,
    /// Nearest neighbour (YOLOv3's darknet).
    Nearest,
}

/// The YOLOv3-style neck between backbone and heads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NeckConfig {
    /// Convolutions in each scale's set, alternating 1x1 (width `w`) and 3x3 (`2w`),
    /// starting and ending with a 1x1; odd. Default 5 (YOLOv3).
    pub convs_per_scale: usize,
    /// Upsampling before concatenation with the finer backbone feature. Default bilinear.
    pub upsample: UpsampleMode,
}

impl Default for NeckConfig {
    fn default() -> Self {
        Self {
            convs_per_scale: 5,
            upsample: UpsampleMode::Bilinear,
        }
    }
}

/// Activation of the object class logits (OD and GD).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClassActivation {
    /// A distribution over classes (the paper's choice, +6.6 mAPg in its ablation).
    Softmax,
    /// Independent per-class sigmoids (YOLOv3; the ablation baseline).
    Sigmoid,
}

/// Object detection + reasoning head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdHeadConfig {
    /// Whether the network has the OD + reasoning head; `false` is GD-only mode (Cornell).
    /// Default true.
    pub enabled: bool,
    /// Anchor boxes `[w, h]` in pixels of a [`ModelConfig::anchor_reference_size`] input,
    /// one list per prediction scale starting at scale 1 (stride 32); the number of lists
    /// is the number of OD scales (3 in the paper, at strides 32, 16, 8).
    pub anchors: Vec<Vec<[f64; 2]>>,
}

impl Default for OdHeadConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            anchors: vec![
                vec![[540.0, 540.0], [480.0, 480.0], [420.0, 420.0]],
                vec![[360.0, 360.0], [300.0, 300.0], [240.0, 240.0]],
                vec![[180.0, 180.0], [120.0, 120.0], [60.0, 60.0]],
            ],
        }
    }
}

/// Grasp detection head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GdHeadConfig {
    /// The prediction scales carrying GD, 1-based (1 = stride 32, 2 = 16, 3 = 8), strictly
    /// increasing. Default `[1, 2]` (the paper); `[1, 2, 3]` is its ablation.
    pub scales: Vec<usize>,
    /// Size anchors `[w = opening, h = jaw]` in pixels of a
    /// [`ModelConfig::anchor_reference_size`] input, one list per entry of `scales`.
    /// Default `[[300, 300]]` at stride 32 and `[[100, 100]]` at stride 16.
    pub size_anchors: Vec<Vec<[f64; 2]>>,
    /// Orientation anchors, degrees (grasp angles are 180-degree periodic). Each size anchor
    /// is combined with each orientation. Default `[0, 45, 90, 135]`.
    pub orientations_deg: Vec<f64>,
    /// Whether GD predicts the grasped object's class (VMRD). Always off in GD-only mode
    /// when the model has no classes.
    pub predict_class: bool,
}

impl Default for GdHeadConfig {
    fn default() -> Self {
        Self {
            scales: vec![1, 2],
            size_anchors: vec![vec![[300.0, 300.0]], vec![[100.0, 100.0]]],
            orientations_deg: vec![0.0, 45.0, 90.0, 135.0],
            predict_class: true,
        }
    }
}

/// The whole network: what [`crate::MultiTaskNet::new`] builds and what a weights file
/// records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Backbone kind, width and depth.
    pub backbone: BackboneConfig,
    /// Input size, channels, normalisation and resizing.
    pub input: InputConfig,
    /// Neck shape.
    pub neck: NeckConfig,
    /// Object class names, in the data set's order (VMRD: [`mtgrasp_data::VMRD_CLASSES`]).
    /// Empty for a GD-only model without classes (Cornell).
    pub classes: Vec<String>,
    /// Class logit activation (OD and GD). Default softmax.
    pub class_activation: ClassActivation,
    /// The object detection + reasoning head (`od.enabled = false`: GD-only mode).
    pub od: OdHeadConfig,
    /// The grasp detection head.
    pub gd: GdHeadConfig,
    /// Input size (pixels) the anchors are given for; anchors are scaled by
    /// `input.size / anchor_reference_size`. Default 608 (the paper's anchors).
    pub anchor_reference_size: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self::vmrd_paper()
    }
}

impl ModelConfig {
    /// The paper's VMRD network: Darknet-53 at 608x608 RGB, OD + reasoning on 3 scales, GD
    /// on scales {1, 2}, softmax classes over the 31 VMRD classes.
    pub fn vmrd_paper() -> Self {
        Self {
            backbone: BackboneConfig::default(),
            input: InputConfig::default(),
            neck: NeckConfig::default(),
            classes: mtgrasp_data::VMRD_CLASSES
                .iter()
                .map(|s| s.to_string())
                .collect(),
            class_activation: ClassActivation::Softmax,
            od: OdHeadConfig::default(),
            gd: GdHeadConfig::default(),
            anchor_reference_size: 608.0,
        }
    }

    /// The paper's GD-on-three-scales ablation: [`ModelConfig::vmrd_paper`] with GD also at
    /// stride 8. The paper does not give that scale's anchor; `[33, 33]` continues the
    /// factor 3 between its stride-32 (300) and stride-16 (100) anchors.
    pub fn vmrd_paper_gd3() -> Self {
        let mut c = Self::vmrd_paper();
        c.gd.scales = vec![1, 2, 3];
        c.gd.size_anchors.push(vec![[33.0, 33.0]]);
        c
    }

    /// The paper's Cornell network: Darknet-19 at 320x320, RG-D input from a 360x360 crop
    /// around the labelled grasps, GD only (no classes) on scales {1, 2} with the paper's
    /// GD anchors scaled from 608.
    pub fn cornell_paper() -> Self {
        Self {
            backbone: BackboneConfig {
                kind: BackboneKind::Darknet19,
                width_multiplier: 1.0,
                depth: None,
            },
            input: InputConfig {
                size: 320,
                mode: InputMode::Rgd,
                depth_clip_m: 1.0,
                resize: ResizeMode::Crop { crop_size: 360 },
            },
            neck: NeckConfig::default(),
            classes: Vec::new(),
            class_activation: ClassActivation::Softmax,
            od: OdHeadConfig {
                enabled: false,
                ..OdHeadConfig::default()
            },
            gd: GdHeadConfig {
                predict_class: false,
                ..GdHeadConfig::default()
            },
            anchor_reference_size: 608.0,
        }
    }

    /// A small Darknet-53-shaped multi-task network that trains on a CPU in seconds: width
    /// 1/8, one residual block per stage, 3-convolution neck sets, the given input size
    /// (a multiple of 32) and classes, everything else as [`ModelConfig::vmrd_paper`].
    pub fn tiny_vmrd(input_size: usize, classes: &[&str]) -> Self {
        let mut c = Self::vmrd_paper();
        c.backbone.width_multiplier = 0.125;
        c.backbone.depth = Some(vec![1, 1, 1, 1, 1]);
        c.neck.convs_per_scale = 3;
        c.input.size = input_size;
        c.classes = classes.iter().map(|s| s.to_string()).collect();
        c
    }

    /// A small Darknet-19-shaped GD-only network (Cornell-like): width 1/8, one (1x1, 3x3)
    /// pair in the last two stages, 3-convolution neck sets, the given input size and input
    /// mode, a letterbox input, everything else as [`ModelConfig::cornell_paper`].
    pub fn tiny_cornell(input_size: usize, mode: InputMode) -> Self {
        let mut c = Self::cornell_paper();
        c.backbone.width_multiplier = 0.125;
        c.backbone.depth = Some(vec![0, 0, 0, 0, 1, 1]);
        c.neck.convs_per_scale = 3;
        c.input.size = input_size;
        c.input.mode = mode;
        c.input.resize = ResizeMode::Letterbox;
        c
    }

    /// The OD head's configuration, `None` in GD-only mode.
    pub fn od_head(&self) -> Option<&OdHeadConfig> {
        self.od.enabled.then_some(&self.od)
    }

    /// Number of object classes `C`.
    pub fn num_classes(&self) -> usize {
        self.classes.len()
    }

    /// Whether the GD head predicts a class (`C` logits per anchor).
    pub fn gd_has_class(&self) -> bool {
        self.gd.predict_class && !self.classes.is_empty()
    }

    /// Number of prediction scales the neck must produce.
    pub fn neck_scales(&self) -> usize {
        let od = self.od_head().map_or(0, |o| o.anchors.len());
        let gd = self.gd.scales.iter().copied().max().unwrap_or(0);
        od.max(gd)
    }

    /// Values per OD anchor: 4 box, 1 objectness, `C` class, `C + 1` FC, `C + 1` CC
    /// (100 for the 31 VMRD classes).
    pub fn od_values(&self) -> usize {
        self.od_layout().values
    }

    /// The channel layout of one OD + reasoning anchor.
    pub fn od_layout(&self) -> AnchorLayout {
        AnchorLayout::od(self.num_classes())
    }

    /// The channel layout of one GD anchor (class logits when
    /// [`ModelConfig::gd_has_class`]).
    pub fn gd_layout(&self) -> AnchorLayout {
        AnchorLayout::gd(if self.gd_has_class() {
            self.num_classes()
        } else {
            0
        })
    }

    /// Values per GD anchor: 4 box, 1 theta offset, 1 graspability, `C` class when
    /// [`ModelConfig::gd_has_class`] (37 for VMRD, 6 for GD-only).
    pub fn gd_values(&self) -> usize {
        self.gd_layout().values
    }

    /// Factor from anchor pixels to network-input pixels.
    pub fn anchor_scale(&self) -> f64 {
        self.input.size as f64 / self.anchor_reference_size
    }

    /// OD anchors of each scale in network-input pixels (`[w, h]`).
    pub fn od_anchors_px(&self) -> Vec<Vec<[f64; 2]>> {
        let s = self.anchor_scale();
        self.od_head()
            .map(|o| {
                o.anchors
                    .iter()
                    .map(|l| l.iter().map(|a| [a[0] * s, a[1] * s]).collect())
                    .collect()
            })
            .unwrap_or_default()
    }

    /// GD anchors of each GD scale (in the order of `gd.scales`) in network-input pixels:
    /// every size anchor combined with every orientation, size-major
    /// (`anchor = size_index * orientations + orientation_index`), as `(w, h, theta_rad)`.
    pub fn gd_anchors_px(&self) -> Vec<Vec<GdAnchor>> {
        let s = self.anchor_scale();
        self.gd
            .size_anchors
            .iter()
            .map(|sizes| {
                sizes
                    .iter()
                    .flat_map(|a| {
                        self.gd.orientations_deg.iter().map(move |&deg| GdAnchor {
                            width: a[0] * s,
                            height: a[1] * s,
                            theta: deg.to_radians(),
                        })
                    })
                    .collect()
            })
            .collect()
    }

    /// Checks every field; the error names the field and the problem. The checks run in
    /// stages, in this order: the bounds on everything that sizes the network, the input
    /// and the backbone, the neck, the anchor reference and the class names, the OD head,
    /// the GD head.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.validate_bounds()?;
        self.validate_input_and_backbone()?;
        self.validate_neck_and_classes()?;
        self.validate_od()?;
        self.validate_gd()
    }

    /// The stage count and the bounds on everything that sizes the network, checked
    /// before anything is built.
    fn validate_bounds(&self) -> Result<(), ModelError> {
        let depth = self.backbone.depth();
        let stages = self.backbone.kind.stage_channels().len();
        if depth.len() != stages {
            return config_error(
                "backbone.depth",
                format!(
                    "{:?} has {stages} stages, got {} entries",
                    self.backbone.kind,
                    depth.len()
                ),
            );
        }
        // Bounds on everything that sizes the network, checked before anything is built
        // (a stage depth of 100000 in a config or a weights file's metadata would
        // otherwise allocate until the process aborts).
        if let Some(i) = depth.iter().position(|&d| d > limits::MAX_STAGE_DEPTH) {
            return config_error(
                "backbone.depth",
                format!(
                    "stage {i} has {} blocks, more than the limit of {}",
                    depth[i],
                    limits::MAX_STAGE_DEPTH
                ),
            );
        }
        if self.classes.len() > limits::MAX_CLASSES {
            return config_error(
                "classes",
                format!(
                    "{} classes, more than the limit of {}",
                    self.classes.len(),
                    limits::MAX_CLASSES
                ),
            );
        }
        if self.neck.convs_per_scale > limits::MAX_NECK_CONVS {
            return config_error(
                "neck.convs_per_scale",
                format!(
                    "{} is more than the limit of {}",
                    self.neck.convs_per_scale,
                    limits::MAX_NECK_CONVS
                ),
            );
        }
        let too_many = |field: &str, n: usize, max: usize| {
            config_error(field, format!("{n} entries, more than the limit of {max}"))
        };
        if let Some(od) = self.od_head()
            && let Some(l) = od.anchors.iter().find(|l| l.len() > limits::MAX_ANCHORS)
        {
            return too_many("od.anchors", l.len(), limits::MAX_ANCHORS);
        }
        if let Some(l) = self
            .gd
            .size_anchors
            .iter()
            .find(|l| l.len() > limits::MAX_ANCHORS)
        {
            return too_many("gd.size_anchors", l.len(), limits::MAX_ANCHORS);
        }
        if self.gd.orientations_deg.len() > limits::MAX_ORIENTATIONS {
            return too_many(
                "gd.orientations_deg",
                self.gd.orientations_deg.len(),
                limits::MAX_ORIENTATIONS,
            );
        }
        Ok(())
    }

    /// The backbone's width and the input: size, depth clip, crop.
    fn validate_input_and_backbone(&self) -> Result<(), ModelError> {
        let m = self.backbone.width_multiplier;
        if !(m.is_finite() && m > 0.0 && m <= 4.0) {
            return config_error(
                "backbone.width_multiplier",
                format!("must be in (0, 4], got {m}"),
            );
        }
        let size = self.input.size;
        if size == 0 || !size.is_multiple_of(MAX_STRIDE) || size > 4096 {
            return config_error(
                "input.size",
                format!("must be a positive multiple of {MAX_STRIDE} up to 4096, got {size}"),
            );
        }
        let clip = self.input.depth_clip_m;
        if !(clip.is_finite() && clip > 0.0) {
            return config_error(
                "input.depth_clip_m",
                format!("must be positive, got {clip}"),
            );
        }
        if let ResizeMode::Crop { crop_size } = self.input.resize
            && crop_size == 0
        {
            return config_error("input.resize.crop_size", "must be positive".into());
        }
        Ok(())
    }

    /// The neck's convolutions, the anchor reference size and the class names.
    fn validate_neck_and_classes(&self) -> Result<(), ModelError> {
        let n = self.neck.convs_per_scale;
        if n.is_multiple_of(2) {
            return config_error(
                "neck.convs_per_scale",
                format!("must be odd (1x1, 3x3, ..., 1x1), got {n}"),
            );
        }
        let r = self.anchor_reference_size;
        if !(r.is_finite() && r > 0.0) {
            return config_error(
                "anchor_reference_size",
                format!("must be positive, got {r}"),
            );
        }
        for (i, name) in self.classes.iter().enumerate() {
            if name.trim().is_empty() {
                return config_error("classes", format!("class {i} has an empty name"));
            }
            if self.classes[..i].contains(name) {
                return config_error("classes", format!("class {name:?} is listed twice"));
            }
        }
        Ok(())
    }

    /// The OD head, when enabled: its classes and anchors.
    fn validate_od(&self) -> Result<(), ModelError> {
        if let Some(od) = self.od_head() {
            if self.classes.is_empty() {
                return config_error(
                    "classes",
                    "the OD head needs at least one class (or set `od.enabled = false` for GD-only)".into(),
                );
            }
            if od.anchors.is_empty() || od.anchors.len() > 3 {
                return config_error(
                    "od.anchors",
                    format!("needs 1 to 3 scales, got {}", od.anchors.len()),
                );
            }
            for (s, list) in od.anchors.iter().enumerate() {
                if list.is_empty() {
                    return config_error("od.anchors", format!("scale {} has no anchor", s + 1));
                }
                for a in list {
                    check_anchor("od.anchors", a)?;
                }
            }
        }
        Ok(())
    }

    /// The GD head: its scales, size anchors and orientations.
    fn validate_gd(&self) -> Result<(), ModelError> {
        let gd = &self.gd;
        if gd.scales.is_empty() {
            return config_error("gd.scales", "needs at least one scale".into());
        }
        if gd.scales.iter().any(|&s| !(1..=3).contains(&s))
            || gd.scales.windows(2).any(|w| w[0] >= w[1])
        {
            return config_error(
                "gd.scales",
                format!(
                    "must be strictly increasing values in 1..=3, got {:?}",
                    gd.scales
                ),
            );
        }
        if gd.size_anchors.len() != gd.scales.len() {
            return config_error(
                "gd.size_anchors",
                format!(
                    "needs one list per GD scale ({}), got {}",
                    gd.scales.len(),
                    gd.size_anchors.len()
                ),
            );
        }
        for (i, list) in gd.size_anchors.iter().enumerate() {
            if list.is_empty() {
                return config_error(
                    "gd.size_anchors",
                    format!("GD scale {} has no size anchor", gd.scales[i]),
                );
            }
            for a in list {
                check_anchor("gd.size_anchors", a)?;
            }
        }
        if gd.orientations_deg.is_empty() {
            return config_error(
                "gd.orientations_deg",
                "needs at least one orientation".into(),
            );
        }
        if gd.orientations_deg.iter().any(|d| !d.is_finite()) {
            return config_error("gd.orientations_deg", "must be finite".into());
        }
        Ok(())
    }
}

/// Upper bounds of a configuration, generous for any network of this family (the paper's
/// Darknet-53 has at most 8 blocks a stage, 31 classes, 3 anchors a scale, 4
/// orientations); [`ModelConfig::validate`] refuses a configuration past them.
pub mod limits {
    /// Blocks (Darknet-53) or convolution pairs (Darknet-19) in one backbone stage.
    pub const MAX_STAGE_DEPTH: usize = 64;
    /// Object classes.
    pub const MAX_CLASSES: usize = 1000;
    /// Convolutions in the neck's set before each scale.
    pub const MAX_NECK_CONVS: usize = 15;
    /// Anchors of one OD scale, or size anchors of one GD scale.
    pub const MAX_ANCHORS: usize = 16;
    /// GD orientation anchors.
    pub const MAX_ORIENTATIONS: usize = 36;
}

/// One GD anchor in network-input pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GdAnchor {
    /// Opening width, pixels.
    pub width: f64,
    /// Jaw size, pixels.
    pub height: f64,
    /// Orientation, radians.
    pub theta: f64,
}

/// A config error naming `field`, as a result.
fn config_error(field: &str, msg: String) -> Result<(), ModelError> {
    Err(ModelError::config(field, msg))
}

/// Checks that anchor `a` of `field` has finite, positive sides.
fn check_anchor(field: &str, a: &[f64; 2]) -> Result<(), ModelError> {
    if a.iter().all(|v| v.is_finite() && *v > 0.0) {
        Ok(())
    } else {
        config_error(field, format!("anchor {a:?} must have positive sides"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_past_the_limits_are_refused_quickly() {
        let mut c = ModelConfig::vmrd_paper();
        c.backbone.depth = Some(vec![1, 2, 100_000, 8, 4]);
        let t = std::time::Instant::now();
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("backbone.depth") && e.contains("limit of 64"),
            "{e}"
        );
        assert!(crate::MultiTaskNet::new(&c, &crate::Device::flex()).is_err());
        assert!(t.elapsed().as_secs_f64() < 1.0);
        let mut c = ModelConfig::vmrd_paper();
        c.gd.orientations_deg = vec![0.0; 1000];
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("gd.orientations_deg") && e.contains("limit"),
            "{e}"
        );
        let mut c = ModelConfig::vmrd_paper();
        c.classes = (0..2000).map(|i| format!("c{i}")).collect();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("limit of 1000")
        );
        let mut c = ModelConfig::vmrd_paper();
        c.neck.convs_per_scale = 10_001;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("limit of 15")
        );
    }

    #[test]
    fn paper_layout_matches_spec() {
        let c = ModelConfig::vmrd_paper();
        c.validate().unwrap();
        assert_eq!(c.od_values(), 100);
        assert_eq!(c.od_values() * 3, 300);
        assert_eq!(c.gd_values(), 37);
        assert_eq!(c.gd_values() * 4, 148);
        assert_eq!(c.neck_scales(), 3);
        let gd = c.gd_anchors_px();
        assert_eq!(gd.len(), 2);
        assert_eq!(gd[0].len(), 4);
        assert!((gd[0][1].theta - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let cornell = ModelConfig::cornell_paper();
        cornell.validate().unwrap();
        assert_eq!(cornell.gd_values(), 6);
        assert_eq!(cornell.neck_scales(), 2);
        // anchors scale with the input size: 300 px at 608 is 300 * 320 / 608 at 320.
        assert!((cornell.gd_anchors_px()[0][0].width - 300.0 * 320.0 / 608.0).abs() < 1e-9);
        ModelConfig::vmrd_paper_gd3().validate().unwrap();
        assert_eq!(scale_stride(1), 32);
        assert_eq!(scale_stride(3), 8);
    }

    #[test]
    fn width_multiplier_rounds_to_multiples_of_eight() {
        let mut b = BackboneConfig::default();
        assert_eq!(b.channels(1024), 1024);
        b.width_multiplier = 0.125;
        assert_eq!(b.channels(32), 8);
        assert_eq!(b.channels(1024), 128);
        b.width_multiplier = 0.3;
        assert_eq!(b.channels(100), 32);
        assert_eq!(b.channels(10), 8);
    }

    #[test]
    fn validation_names_the_field() {
        let mut c = ModelConfig::vmrd_paper();
        c.input.size = 600;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("input.size"), "{e}");
        let mut c = ModelConfig::vmrd_paper();
        c.gd.scales = vec![2, 1];
        assert!(c.validate().unwrap_err().to_string().contains("gd.scales"));
        let mut c = ModelConfig::vmrd_paper();
        c.backbone.depth = Some(vec![1, 1]);
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("backbone.depth")
        );
        let mut c = ModelConfig::vmrd_paper();
        c.neck.convs_per_scale = 4;
        assert!(c.validate().is_err());
        let mut c = ModelConfig::vmrd_paper();
        c.classes.clear();
        assert!(c.validate().unwrap_err().to_string().contains("classes"));
    }

    #[test]
    fn toml_round_trip_and_partial_files() {
        let c = ModelConfig::cornell_paper();
        let text = toml::to_string(&c).unwrap();
        let back: ModelConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        // A file states only what differs from the defaults.
        let partial: ModelConfig =
            toml::from_str("[backbone]\nwidth_multiplier = 0.5\n[input]\nsize = 320\n").unwrap();
        assert_eq!(partial.backbone.width_multiplier, 0.5);
        assert_eq!(partial.input.size, 320);
        assert_eq!(partial.classes.len(), 31);
        assert!(toml::from_str::<ModelConfig>("[input]\nsise = 320\n").is_err());
    }
}
