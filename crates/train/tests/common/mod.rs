//! Shared by the training tests: the tiny Cornell run they start from, and a weights
//! file read back tensor by tensor.
#![allow(dead_code)] // each test file uses its part

use mtgrasp_data::augment::AugmentConfig;
use mtgrasp_model::{InputMode, ModelConfig};
use mtgrasp_train::config::{
    DataConfig, LoopConfig, LrSchedule, OptimConfig, SplitKind, TrainConfig,
};
use safetensors::SafeTensors;
use std::path::Path;

/// A tiny Cornell run: an RGB `tiny_cornell` at 64 px on the data in `data`, SGD, batch 2,
/// `epochs` epochs, output in `out`.
pub fn config(data: &Path, out: &Path, epochs: u32) -> TrainConfig {
    TrainConfig {
        data: DataConfig {
            path: data.to_path_buf(),
            format: None,
            split: SplitKind::Image,
            folds: 4,
            fold: 0,
            train_fraction: 0.9,
            split_seed: 0,
            extra_train: Vec::new(),
        },
        model: ModelConfig::tiny_cornell(64, InputMode::Rgb),
        optim: OptimConfig::Sgd {
            lr: 1e-2,
            momentum: 0.9,
            dampening: 0.0,
            nesterov: false,
            weight_decay: 5e-4,
            clip_norm: None,
        },
        schedule: LrSchedule::Step {
            every_epochs: 1,
            factor: 0.5,
        },
        train: LoopConfig {
            epochs,
            batch: 2,
            seed: 11,
            out: out.to_path_buf(),
            prefetch: 1,
            progress: false,
            ..LoopConfig::default()
        },
        augment: AugmentConfig {
            max_rotation_deg: 10.0,
            ..AugmentConfig::default()
        },
        loss: Default::default(),
        postprocess: Default::default(),
        validation: Default::default(),
    }
}

/// Every tensor of a weights file, by name.
pub fn read_weights(path: &Path) -> Vec<(String, Vec<f32>)> {
    let bytes = std::fs::read(path).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let mut out: Vec<(String, Vec<f32>)> = st
        .tensors()
        .into_iter()
        .map(|(name, view)| {
            let v = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            (name, v)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}
