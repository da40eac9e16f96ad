//! What can go wrong while simulating or writing a synthetic data set.

use mtgrasp_data::DataError;
use std::path::PathBuf;
use thiserror::Error;

/// An error of the simulator.
#[derive(Debug, Error)]
pub enum SimError {
    /// A configuration or stored-pile value is out of range (message says which).
    #[error("invalid simulation setting: {0}")]
    Invalid(String),
    /// Writing the data set failed (through the data crate: file and reason).
    #[error(transparent)]
    Data(#[from] DataError),
    /// A file of an earlier run (a pile's `World/ID.json`, `synth.json`) could not be read,
    /// parsed or used (message says why).
    #[error("{}: {message}", path.display())]
    StoredFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Encoding an image failed.
    #[error("encoding {what}: {message}")]
    Encode {
        /// Which image.
        what: String,
        /// Encoder message.
        message: String,
    },
}

impl SimError {
    /// An [`SimError::Invalid`] with this message.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::Invalid(message.into())
    }
}
