//! The crate's error type.

use mtgrasp_data::DataError;
use mtgrasp_model::ModelError;
use mtgrasp_scene::SceneError;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// What can stop a prediction.
#[derive(Debug, Error)]
pub enum InferError {
    /// A data file (image, depth).
    #[error(transparent)]
    Data(#[from] DataError),
    /// The network: configuration, input, weights.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Post-processing or planning.
    #[error("post-processing: {0}")]
    Scene(#[from] SceneError),
    /// A file or folder that cannot be read, found, used or written.
    #[error("{}: {message}", path.display())]
    File {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A request that cannot be run as asked (a threshold out of range, no output).
    #[error("{0}")]
    Invalid(String),
}

impl InferError {
    /// A file error on `path`.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        Self::File {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}
