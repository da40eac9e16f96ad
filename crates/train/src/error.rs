//! The crate's error type.

use crate::config::ConfigError;
use mtgrasp_data::DataError;
use mtgrasp_data::split::SplitError;
use mtgrasp_model::ModelError;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// What can stop a training run, a validation or a prediction.
#[derive(Debug, Error)]
pub enum TrainError {
    /// The configuration file.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A data file (image, depth, labels).
    #[error(transparent)]
    Data(#[from] DataError),
    /// The data split.
    #[error("data split: {0}")]
    Split(#[from] SplitError),
    /// The network: configuration, input, weights.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Post-processing of detections.
    #[error("post-processing: {0}")]
    Scene(#[from] mtgrasp_scene::SceneError),
    /// Running the network (validation).
    #[error(transparent)]
    Infer(#[from] mtgrasp_infer::InferError),
    /// Scoring validation predictions.
    #[error("validation: {0}")]
    Eval(#[from] mtgrasp_eval::EvalError),
    /// A checkpoint or output file that cannot be written, read or used.
    #[error("{}: {message}", path.display())]
    File {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Training itself went wrong (a diverged loss, an inconsistent resume).
    #[error("{0}")]
    Run(String),
}

impl TrainError {
    /// A file error on `path`.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        Self::File {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
