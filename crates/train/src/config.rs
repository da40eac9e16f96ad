//! The training configuration (`--config FILE.toml`) and its checks.
//!
//! ```toml
//! [data]
//! path = "data/cornell"   # relative to the current folder
//! split = "image"                   # image | object | ratio | image-sets (VMRD)
//! folds = 5
//! fold = 0
//!
//! [model]                           # a preset, then any ModelConfig field to override
//! preset = "cornell-tiny"
//! input = { size = 160 }
//!
//! [optim]
//! kind = "sgd"                      # sgd | adam
//! lr = 1e-3
//!
//! [schedule]
//! kind = "step"                     # step | constant
//! every_epochs = 30
//! factor = 0.5
//!
//! [train]
//! epochs = 100
//! batch = 2
//! seed = 0
//! out = "runs/cornell-tiny"
//!
//! [augment]                         # mtgrasp_data::augment::AugmentConfig
//! max_rotation_deg = 15
//! ```
//!
//! Every section but `[data]` may be left out (documented defaults). An unknown key is an
//! error naming the key (and, outside `[model]`, its line); so is a missing data folder.
//! The configuration actually used, with the model preset expanded, is saved beside the
//! checkpoints as `config.toml` and loads back to the same [`TrainConfig`].

use mtgrasp_data::DatasetFormat;
use mtgrasp_data::augment::AugmentConfig;
use mtgrasp_model::{InputMode, ModelConfig};
use mtgrasp_scene::PostprocessConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

pub use crate::schedule::LrSchedule;

/// A configuration that cannot be read or used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read or written.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The file is not valid TOML or has a wrong or unknown key.
    #[error("{}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (key, line and column when known).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{}: {field}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Dotted key of the field (`train.batch`).
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// How the data set is split into training and test images.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SplitKind {
    /// Image-wise k-fold: images shuffled into `folds` folds.
    Image,
    /// Object-wise k-fold: all images of one object in one fold (needs object ids).
    Object,
    /// One split, the first `train_fraction` of the shuffled ids for training (GG-CNN's
    /// 90/10 protocol); `fold` is ignored.
    Ratio,
    /// VMRD's own `ImageSets/Main/{trainval,test}.txt`; `fold` is ignored.
    ImageSets,
}

impl SplitKind {
    /// The name used in files and tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Image => "image",
            Self::Object => "object",
            Self::Ratio => "ratio",
            Self::ImageSets => "image-sets",
        }
    }
}

/// `[data]`: which images, and which of them are held out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Data set folder (relative paths are relative to the current folder).
    pub path: PathBuf,
    /// Layout; guessed from the folder when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<DatasetFormat>,
    /// Split protocol. Default image-wise.
    #[serde(default = "default_split")]
    pub split: SplitKind,
    /// Folds of a k-fold split. Default 5.
    #[serde(default = "default_folds")]
    pub folds: usize,
    /// The fold held out for validation (0-based). Default 0.
    #[serde(default)]
    pub fold: usize,
    /// Share of the images used for training by the ratio split. Default 0.9.
    #[serde(default = "default_train_fraction")]
    pub train_fraction: f64,
    /// Seed of the split (kept apart from the training seed so that changing the latter
    /// keeps the folds). Default 0.
    #[serde(default)]
    pub split_seed: u64,
    /// More data sets of the same layout and classes whose images all go to training
    /// (their `trainval` image set when they have one, else every image), never to
    /// validation: e.g. the closed loop's frames after removals (`sim-bench
    /// --export-frames`). Ids must not repeat across the sets. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_train: Vec<PathBuf>,
}

fn default_split() -> SplitKind {
    SplitKind::Image
}
fn default_folds() -> usize {
    5
}
fn default_train_fraction() -> f64 {
    0.9
}

/// The optimiser (`[optim]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum OptimConfig {
    /// SGD with momentum (the paper's best).
    Sgd {
        /// Base learning rate. Default 1e-3.
        #[serde(default = "default_lr")]
        lr: f64,
        /// Momentum factor. Default 0.9.
        #[serde(default = "default_momentum")]
        momentum: f64,
        /// Momentum dampening. Default 0 (PyTorch's SGD; burn's own default is 0.1).
        #[serde(default)]
        dampening: f64,
        /// Nesterov momentum. Default false.
        #[serde(default)]
        nesterov: bool,
        /// L2 weight decay. Default 5e-4 (YOLOv3's).
        #[serde(default = "default_weight_decay")]
        weight_decay: f64,
        /// Clip the gradient to this L2 norm per parameter; `None` (default) does not clip.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        clip_norm: Option<f64>,
    },
    /// Adam.
    Adam {
        /// Base learning rate. Default 1e-3.
        #[serde(default = "default_lr")]
        lr: f64,
        /// First-moment decay. Default 0.9.
        #[serde(default = "default_beta1")]
        beta1: f64,
        /// Second-moment decay. Default 0.999.
        #[serde(default = "default_beta2")]
        beta2: f64,
        /// Numerical floor. Default 1e-8.
        #[serde(default = "default_epsilon")]
        epsilon: f64,
        /// L2 weight decay. Default 5e-4.
        #[serde(default = "default_weight_decay")]
        weight_decay: f64,
        /// Clip the gradient to this L2 norm per parameter; `None` (default) does not clip.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        clip_norm: Option<f64>,
        /// Update each parameter in one pass over memory (`mtgrasp_train::fused_adam`, burn's
        /// numbers to the bit) instead of burn's Adam (`false`). Default true.
        #[serde(default = "default_fused", skip_serializing_if = "is_true")]
        fused: bool,
    },
}

fn default_fused() -> bool {
    true
}
fn is_true(b: &bool) -> bool {
    *b
}

fn default_lr() -> f64 {
    1e-3
}
fn default_momentum() -> f64 {
    0.9
}
fn default_weight_decay() -> f64 {
    5e-4
}
fn default_beta1() -> f64 {
    0.9
}
fn default_beta2() -> f64 {
    0.999
}
fn default_epsilon() -> f64 {
    1e-8
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self::Sgd {
            lr: default_lr(),
            momentum: default_momentum(),
            dampening: 0.0,
            nesterov: false,
            weight_decay: default_weight_decay(),
            clip_norm: None,
        }
    }
}

impl OptimConfig {
    /// The base learning rate.
    pub fn lr(&self) -> f64 {
        match *self {
            Self::Sgd { lr, .. } | Self::Adam { lr, .. } => lr,
        }
    }

    /// `"sgd"` or `"adam"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Sgd { .. } => "sgd",
            Self::Adam { .. } => "adam",
        }
    }

    /// Checks every value; the error is `(field, message)`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |f: &str, m: String| Err((format!("optim.{f}"), m));
        let lr = self.lr();
        if !(lr.is_finite() && lr > 0.0) {
            return bad("lr", format!("must be positive, got {lr}"));
        }
        let (wd, clip) = match *self {
            Self::Sgd {
                momentum,
                dampening,
                weight_decay,
                clip_norm,
                ..
            } => {
                if !(0.0..1.0).contains(&momentum) {
                    return bad("momentum", format!("must be in [0, 1), got {momentum}"));
                }
                if !(0.0..=1.0).contains(&dampening) {
                    return bad("dampening", format!("must be in [0, 1], got {dampening}"));
                }
                (weight_decay, clip_norm)
            }
            Self::Adam {
                beta1,
                beta2,
                epsilon,
                weight_decay,
                clip_norm,
                ..
            } => {
                for (name, b) in [("beta1", beta1), ("beta2", beta2)] {
                    if !(0.0..1.0).contains(&b) {
                        return bad(name, format!("must be in [0, 1), got {b}"));
                    }
                }
                if !(epsilon.is_finite() && epsilon > 0.0) {
                    return bad("epsilon", format!("must be positive, got {epsilon}"));
                }
                (weight_decay, clip_norm)
            }
        };
        if !(wd.is_finite() && wd >= 0.0) {
            return bad("weight_decay", format!("must be >= 0, got {wd}"));
        }
        if let Some(c) = clip
            && !(c.is_finite() && c > 0.0)
        {
            return bad("clip_norm", format!("must be positive, got {c}"));
        }
        Ok(())
    }
}

/// `[train]`: the loop itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopConfig {
    /// Epochs to train (the total, counting those before a resume). Default 100.
    pub epochs: u32,
    /// Images per optimiser step, `1..=`[`MAX_BATCH`]. Default 2 (the paper).
    pub batch: usize,
    /// Seed of the initial weights, the data order and the augmentation. Default 0.
    pub seed: u64,
    /// Validate on the test fold every this many epochs (and after the last one);
    /// 0 never validates (then no "best" checkpoint is kept). Default 1.
    pub validate_every: u32,
    /// Also save the `last` checkpoint every this many optimiser steps within an epoch;
    /// 0 (default) saves at the end of each epoch only.
    pub checkpoint_every_steps: u64,
    /// burn backend: `flex` (CPU, default), `cuda`, `cuda:N`, `wgpu`, `wgpu:N`, `wgpu:cpu`
    /// (`mtgrasp_model::device_from_name`).
    pub device: String,
    /// Output folder (checkpoints, `metrics.csv`, `curves.png`, `config.toml`).
    pub out: PathBuf,
    /// Batches prepared ahead by a background thread (decoding, augmentation, input
    /// tensors' pixels); 0 prepares them on the training thread. Default 2.
    pub prefetch: usize,
    /// Keep every decoded training image in memory (faster epochs, more memory). Default
    /// true.
    pub cache_images: bool,
    /// Draw a progress bar on the terminal. Default true (the CLI turns it off when the
    /// output is not a terminal).
    pub progress: bool,
    /// Start from this weights file instead of a random initialisation (fine-tuning a
    /// pre-trained network): its stored model configuration must equal `[model]`; the
    /// optimiser, schedule and epochs start afresh. Default none. A resumed run continues
    /// from its own checkpoint and must name the same file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init: Option<PathBuf>,
    /// The convolutions of the training step: `"burn"` (burn's, the reference; default)
    /// or `"gemm"` (written as matrix products, `mtgrasp_model::gemm_conv`; the same
    /// function and gradients to 1e-4, a speed choice only).
    pub conv: mtgrasp_model::gemm_conv::TrainingConv,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            epochs: 100,
            batch: 2,
            seed: 0,
            validate_every: 1,
            checkpoint_every_steps: 0,
            device: "flex".into(),
            out: PathBuf::from("runs/train"),
            prefetch: 2,
            cache_images: true,
            progress: true,
            init: None,
            conv: Default::default(),
        }
    }
}

/// The whole training configuration. Build it with [`TrainConfig::from_toml`] or
/// [`TrainConfig::load`], which expand the `[model]` preset and check everything.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Data set and split.
    pub data: DataConfig,
    /// The network (preset expanded).
    pub model: ModelConfig,
    /// Optimiser.
    #[serde(default)]
    pub optim: OptimConfig,
    /// Learning-rate schedule.
    #[serde(default)]
    pub schedule: LrSchedule,
    /// The loop.
    #[serde(default)]
    pub train: LoopConfig,
    /// Augmentation of the training images (validation images are not augmented).
    #[serde(default = "default_augment")]
    pub augment: AugmentConfig,
    /// The loss terms' weights and variants.
    #[serde(default)]
    pub loss: mtgrasp_model::LossConfig,
    /// Post-processing used to score validation predictions.
    #[serde(default)]
    pub postprocess: PostprocessConfig,
    /// How validation predictions are scored.
    #[serde(default)]
    pub validation: ValidationConfig,
}

/// `[validation]`: scoring choices for the per-epoch validation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValidationConfig {
    /// mAPg over the classes that occur in the test images only (default true). The
    /// reference averages over every class of the list, a class without ground truth
    /// counting 0, which caps mAPg at (classes present) / 31 on data sets that use a few
    /// classes (simulated piles); on full VMRD both give the same number.
    /// `mtgrasp eval vmrd` scores the reference way unless told otherwise.
    pub skip_classes_without_ground_truth: bool,
}

impl Default for ValidationConfig {
    fn default() -> Self {
        Self {
            skip_classes_without_ground_truth: true,
        }
    }
}

fn default_augment() -> AugmentConfig {
    AugmentConfig::default()
}

/// The largest `train.batch`: a batch beyond it is a typo, not a run (each image of a
/// batch is held decoded and as activations at once).
pub const MAX_BATCH: usize = 4096;

/// Names of the model presets accepted by `[model] preset = ...`.
pub const MODEL_PRESETS: [&str; 5] = [
    "vmrd-paper",
    "vmrd-paper-gd3",
    "cornell-paper",
    "vmrd-tiny",
    "cornell-tiny",
];

/// The model configuration a preset names.
///
/// `cornell-tiny` is [`ModelConfig::tiny_cornell`] at 160x160 RG-D with the paper's
/// 360x360 Cornell crop; `vmrd-tiny` is [`ModelConfig::tiny_vmrd`] at 128x128 with the
/// 31 VMRD classes.
pub fn model_preset(name: &str) -> Option<ModelConfig> {
    Some(match name {
        "vmrd-paper" => ModelConfig::vmrd_paper(),
        "vmrd-paper-gd3" => ModelConfig::vmrd_paper_gd3(),
        "cornell-paper" => ModelConfig::cornell_paper(),
        "vmrd-tiny" => ModelConfig::tiny_vmrd(128, &mtgrasp_data::VMRD_CLASSES),
        "cornell-tiny" => {
            let mut c = ModelConfig::tiny_cornell(160, InputMode::Rgd);
            c.input.resize = mtgrasp_model::ResizeMode::Crop { crop_size: 360 };
            c
        }
        _ => return None,
    })
}

/// Writes `over` into `base`: tables merge key by key, any other value replaces. A table
/// with a `kind` key (a tagged choice such as `input.resize`) replaces the old one whole.
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) if !o.contains_key("kind") => {
                merge(b, o)
            }
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// The `[model]` table of a config file to a [`ModelConfig`]: the preset (or the
/// defaults, the paper's VMRD network) with the other keys laid over it.
pub fn resolve_model(table: &toml::Table) -> Result<ModelConfig, String> {
    let mut over = table.clone();
    let base = match over.remove("preset") {
        None => ModelConfig::default(),
        Some(toml::Value::String(name)) => model_preset(&name).ok_or_else(|| {
            format!(
                "unknown preset {name:?}; known presets: {}",
                MODEL_PRESETS.join(", ")
            )
        })?,
        Some(other) => return Err(format!("preset must be a string, got {other}")),
    };
    // Check the overrides on their own first, so that an unknown key is reported as the
    // user wrote it, not lost in the merged table.
    let text = toml::to_string(&over).map_err(|e| e.to_string())?;
    toml::from_str::<ModelConfig>(&text).map_err(|e| e.message().to_string())?;
    let mut merged = toml::Table::try_from(&base).map_err(|e| e.to_string())?;
    merge(&mut merged, &over);
    let text = toml::to_string(&merged).map_err(|e| e.to_string())?;
    toml::from_str::<ModelConfig>(&text).map_err(|e| e.message().to_string())
}

/// The words serde and toml use for a number that does not fit, said as "too large" (or
/// "negative") with the limit: `invalid value: integer `4294967296`, expected u32` becomes
/// `4294967296 is too large: at most 4294967295 here`. Other messages are unchanged.
fn explain_numbers(message: String) -> String {
    let max_of = |ty: &str| -> Option<u128> {
        Some(match ty {
            "u8" => u8::MAX.into(),
            "u16" => u16::MAX.into(),
            "u32" => u32::MAX.into(),
            "u64" | "usize" => u64::MAX.into(),
            "i8" => i8::MAX as u128,
            "i16" => i16::MAX as u128,
            "i32" => i32::MAX as u128,
            "i64" | "isize" => i64::MAX as u128,
            _ => return None,
        })
    };
    let mut out = Vec::new();
    for line in message.lines() {
        let fixed = (|| {
            if line.trim() == "floating-point number overflowed" {
                return Some(
                    "the number is too large (a float holds at most about 1.8e308)".to_string(),
                );
            }
            let rest = line.trim().strip_prefix("invalid ")?;
            let rest = rest
                .strip_prefix("value: integer `")
                .or_else(|| rest.strip_prefix("type: integer `"))?;
            let (number, tail) = rest.split_once('`')?;
            if tail.starts_with(" as i128") {
                return Some(format!(
                    "{number} is too large: TOML integers hold at most {}",
                    i64::MAX
                ));
            }
            let ty = tail.strip_prefix(", expected ")?.trim();
            if number.starts_with('-') {
                return Some(format!(
                    "{number} is negative: a whole number from 0 is expected"
                ));
            }
            Some(format!(
                "{number} is too large: at most {} here",
                max_of(ty)?
            ))
        })();
        out.push(fixed.unwrap_or_else(|| line.to_string()));
    }
    let mut text = out.join("\n");
    if message.ends_with('\n') {
        text.push('\n');
    }
    text
}

impl TrainConfig {
    /// Parses a configuration from TOML text; `origin` names the file in errors. Checks
    /// every value (not the data path: see [`TrainConfig::check_paths`]).
    pub fn from_toml(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let parse = |message: String| ConfigError::Parse {
            path: origin.to_path_buf(),
            message: explain_numbers(message),
        };
        let mut table: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let model_table = match table.remove("model") {
            None => toml::Table::new(),
            Some(toml::Value::Table(t)) => t,
            Some(_) => return Err(parse("`model` must be a table".into())),
        };
        let model = resolve_model(&model_table).map_err(|m| parse(format!("[model]: {m}")))?;
        // Parse the rest from the original text so that errors keep their line numbers;
        // the model section is checked above and swapped in afterwards.
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Rest {
            data: DataConfig,
            #[serde(default, rename = "model")]
            _model: Option<toml::Value>,
            #[serde(default)]
            optim: OptimConfig,
            #[serde(default)]
            schedule: LrSchedule,
            #[serde(default)]
            train: LoopConfig,
            #[serde(default = "default_augment")]
            augment: AugmentConfig,
            #[serde(default)]
            loss: mtgrasp_model::LossConfig,
            #[serde(default)]
            postprocess: PostprocessConfig,
            #[serde(default)]
            validation: ValidationConfig,
        }
        let rest: Rest = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let cfg = Self {
            data: rest.data,
            model,
            optim: rest.optim,
            schedule: rest.schedule,
            train: rest.train,
            augment: rest.augment,
            loss: rest.loss,
            postprocess: rest.postprocess,
            validation: rest.validation,
        };
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// Reads and parses a configuration file (see [`TrainConfig::from_toml`]).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let io = |message: String| ConfigError::Io {
            path: path.to_path_buf(),
            message,
        };
        let bytes =
            mtgrasp_data::bounded::read_limited(path, mtgrasp_data::bounded::MAX_TEXT_BYTES)
                .map_err(|e| io(e.message))?;
        let text = String::from_utf8(bytes).map_err(|e| io(format!("not UTF-8 text: {e}")))?;
        Self::from_toml(&text, path)
    }

    /// The configuration as TOML, loadable by [`TrainConfig::from_toml`].
    pub fn to_toml(&self) -> Result<String, String> {
        toml::to_string(self).map_err(|e| format!("cannot write the config as TOML: {e}"))
    }

    /// Checks every value; errors name the file and field. Besides each part's own
    /// checks: `train.batch` in `1..=`[`MAX_BATCH`], `augment.max_rotation_deg` in
    /// `[0, 180]` (a rotation of more than half a turn is one of less).
    pub fn validate(&self, origin: &Path) -> Result<(), ConfigError> {
        let invalid = |field: &str, message: String| ConfigError::Invalid {
            path: origin.to_path_buf(),
            field: field.to_string(),
            message,
        };
        self.model.validate().map_err(|e| match e {
            mtgrasp_model::ModelError::Config { field, message } => {
                invalid(&format!("model.{field}"), message)
            }
            other => invalid("model", other.to_string()),
        })?;
        let d = &self.data;
        if matches!(d.split, SplitKind::Image | SplitKind::Object) {
            if d.folds < 2 {
                return Err(invalid(
                    "data.folds",
                    format!("must be at least 2, got {}", d.folds),
                ));
            }
            if d.fold >= d.folds {
                return Err(invalid(
                    "data.fold",
                    format!("must be below data.folds ({}), got {}", d.folds, d.fold),
                ));
            }
        }
        if !(d.train_fraction > 0.0 && d.train_fraction < 1.0) {
            return Err(invalid(
                "data.train_fraction",
                format!("must be in (0, 1), got {}", d.train_fraction),
            ));
        }
        self.optim.validate().map_err(|(f, m)| invalid(&f, m))?;
        self.schedule
            .validate()
            .map_err(|m| invalid("schedule", m))?;
        let t = &self.train;
        if t.epochs == 0 {
            return Err(invalid("train.epochs", "must be at least 1".into()));
        }
        if t.batch == 0 || t.batch > MAX_BATCH {
            return Err(invalid(
                "train.batch",
                format!("must be in 1..={MAX_BATCH}, got {}", t.batch),
            ));
        }
        if t.device.trim().is_empty() {
            return Err(invalid(
                "train.device",
                "must name a backend (flex, cuda, wgpu)".into(),
            ));
        }
        self.augment.validate().map_err(|m| invalid("augment", m))?;
        let rot = self.augment.max_rotation_deg;
        if rot > 180.0 {
            let shown = if rot < 1e6 {
                rot.to_string()
            } else {
                format!("{rot:e}")
            };
            return Err(invalid(
                "augment.max_rotation_deg",
                format!("must be in [0, 180] degrees, got {shown}"),
            ));
        }
        self.loss
            .validate()
            .map_err(|e| invalid("loss", e.to_string()))?;
        self.postprocess
            .validate()
            .map_err(|e| invalid("postprocess", e.to_string()))?;
        Ok(())
    }

    /// Checks that the data folder and the `train.init` weights exist (an error naming the
    /// path otherwise).
    pub fn check_paths(&self, origin: &Path) -> Result<(), ConfigError> {
        if !self.data.path.is_dir() {
            return Err(ConfigError::Invalid {
                path: origin.to_path_buf(),
                field: "data.path".into(),
                message: format!("{} is not a folder", self.data.path.display()),
            });
        }
        if let Some(w) = &self.train.init
            && !w.is_file()
        {
            return Err(ConfigError::Invalid {
                path: origin.to_path_buf(),
                field: "train.init".into(),
                message: format!("{} is not a weights file", w.display()),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str =
        "[data]\npath = \"/nonexistent/cornell\"\n[model]\npreset = \"cornell-tiny\"\n";

    fn parse(text: &str) -> Result<TrainConfig, ConfigError> {
        TrainConfig::from_toml(text, Path::new("test.toml"))
    }

    /// The error message of a config that must be refused.
    fn parse_error(text: &str) -> String {
        parse(text).unwrap_err().to_string()
    }

    #[test]
    fn numbers_that_do_not_fit_are_too_large_not_type_errors() {
        let cases = [
            (
                "[train]\nepochs = 4294967296\n",
                "4294967296 is too large: at most 4294967295 here",
            ),
            (
                "[train]\nepochs = 99999999999999999999\n",
                "is too large: TOML integers hold at most",
            ),
            ("[train]\nepochs = -3\n", "-3 is negative"),
            ("[optim]\nlr = 1e400\n", "the number is too large"),
        ];
        for (extra, want) in cases {
            let text = format!("{MINIMAL}{extra}");
            let e = TrainConfig::from_toml(&text, Path::new("c.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{extra}: {e}");
            assert!(!e.contains("invalid type"), "{e}");
        }
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = parse(MINIMAL).unwrap();
        assert_eq!(c.optim.name(), "sgd");
        assert_eq!(c.optim.lr(), 1e-3);
        assert_eq!(c.train.batch, 2);
        assert_eq!(c.train.epochs, 100);
        assert_eq!(c.schedule, LrSchedule::default());
        assert_eq!(c.data.split, SplitKind::Image);
        assert_eq!((c.data.folds, c.data.fold), (5, 0));
        assert_eq!(c.model, model_preset("cornell-tiny").unwrap());
        assert_eq!(c.train.device, "flex");
    }

    #[test]
    fn model_overrides_merge_over_the_preset() {
        let text = format!(
            "{MINIMAL}input = {{ size = 224, resize = {{ kind = \"letterbox\" }} }}\nbackbone = {{ width_multiplier = 0.25 }}\n"
        );
        let c = parse(&text).unwrap();
        assert_eq!(c.model.input.size, 224);
        assert_eq!(c.model.input.mode, InputMode::Rgd, "kept from the preset");
        assert_eq!(c.model.input.resize, mtgrasp_model::ResizeMode::Letterbox);
        assert_eq!(c.model.backbone.width_multiplier, 0.25);
        assert_eq!(
            c.model.backbone.depth,
            model_preset("cornell-tiny").unwrap().backbone.depth
        );
    }

    #[test]
    fn saved_config_loads_back_identical() {
        let text = format!(
            "{MINIMAL}[optim]\nkind = \"adam\"\nlr = 0.01\n[schedule]\nkind = \"constant\"\n[train]\nepochs = 3\nout = \"x\"\n[augment]\ncrop = [300, 300]\n"
        );
        let c = parse(&text).unwrap();
        let saved = c.to_toml().unwrap();
        let back = parse(&saved).unwrap();
        assert_eq!(back, c);
        assert!(
            !saved.contains("preset"),
            "the saved file is self-contained"
        );
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = parse_error(&format!("{MINIMAL}[train]\nepoch = 3\n"));
        assert!(
            e.contains("test.toml") && e.contains("epoch") && e.contains("line"),
            "{e}"
        );
        let e = parse_error(&format!("{MINIMAL}[trian]\n"));
        assert!(e.contains("trian"), "{e}");
        let e = parse_error(&format!("{MINIMAL}input = {{ sise = 3 }}\n"));
        assert!(e.contains("sise") && e.contains("[model]"), "{e}");
        let e = parse_error(&format!("{MINIMAL}[optim]\nkind = \"sgd\"\nbeta1 = 0.9\n"));
        assert!(e.contains("beta1"), "{e}");
        let e = parse_error("[data]\npath = \"x\"\n[model]\npreset = \"huge\"\n");
        assert!(e.contains("huge") && e.contains("cornell-tiny"), "{e}");
        let e = parse_error("[model]\npreset = \"cornell-tiny\"\n");
        assert!(e.contains("data"), "{e}");
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases = [
            ("[train]\nbatch = 0\n", "train.batch"),
            ("[train]\nbatch = 1000000000\n", "train.batch"),
            (
                "[augment]\nmax_rotation_deg = 1e308\n",
                "augment.max_rotation_deg",
            ),
            (
                "[augment]\nmax_rotation_deg = 181.0\n",
                "augment.max_rotation_deg",
            ),
            ("[train]\nepochs = 0\n", "train.epochs"),
            ("[optim]\nkind = \"sgd\"\nlr = -1.0\n", "optim.lr"),
            (
                "[optim]\nkind = \"sgd\"\nmomentum = 1.5\n",
                "optim.momentum",
            ),
            (
                "[schedule]\nkind = \"step\"\nevery_epochs = 0\nfactor = 0.5\n",
                "every_epochs",
            ),
            ("[augment]\nflip_horizontal = 2.0\n", "flip_horizontal"),
            ("[loss]\nlambda_noobj = -1.0\n", "lambda_noobj"),
        ];
        for (extra, field) in cases {
            let e = parse_error(&format!("{MINIMAL}{extra}"));
            assert!(e.contains(field), "{extra}: {e}");
        }
        let e = parse_error("[data]\npath = \"x\"\nfold = 5\n[model]\npreset = \"cornell-tiny\"\n");
        assert!(e.contains("data.fold"), "{e}");
        let e = parse_error(&format!("{MINIMAL}input = {{ size = 100 }}\n"));
        assert!(e.contains("model.input.size"), "{e}");
    }

    #[test]
    fn missing_data_folder_is_named() {
        let c = parse(MINIMAL).unwrap();
        let e = c
            .check_paths(Path::new("test.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/nonexistent/cornell") && e.contains("data.path"),
            "{e}"
        );
    }

    #[test]
    fn every_preset_is_valid() {
        for name in MODEL_PRESETS {
            model_preset(name).unwrap().validate().unwrap();
        }
    }
}

#[cfg(test)]
mod shipped_configs {
    use super::*;

    /// Every config shipped in the workspace's `configs/` folder parses and validates.
    #[test]
    fn workspace_configs_are_valid() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let c = TrainConfig::load(&p).unwrap_or_else(|e| panic!("{e}"));
                c.to_toml().unwrap();
                n += 1;
            }
        }
        assert!(
            n >= 4,
            "expected the four shipped configs in {}",
            dir.display()
        );
    }
}
