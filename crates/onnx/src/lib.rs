//! mtgrasp's network outside burn: export to ONNX ([`export`]), and running an exported
//! graph with ONNX Runtime ([`runtime`], cargo feature `ort`).
//!
//! burn 0.22 has no ONNX export, so the graph is written here from the network's modules
//! (batch norm folded into the convolutions), with the few protobuf messages it needs as
//! hand-written prost structs ([`proto`]). The exported graph computes exactly
//! [`mtgrasp_model::HeadOutputs`]; tests check it against the burn network with tract
//! (pure Rust) and, when the library is present, ONNX Runtime.
//!
//! It sits beside `mtgrasp-infer` above `mtgrasp-model`, and links no training code.

pub mod export;
pub mod flops;
pub mod proto;
#[cfg(feature = "ort")]
pub mod runtime;

pub use export::{ExportOptions, export, output_names, to_bytes, write_onnx};
pub use flops::{NodeShape, conv_flops, node_shapes};

use std::path::PathBuf;

/// What can go wrong exporting or running a graph.
#[derive(Debug, thiserror::Error)]
pub enum OnnxError {
    /// The network or an option cannot be exported / run as asked.
    #[error("{0}")]
    Invalid(String),
    /// A file could not be written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// ONNX Runtime is missing or refused the graph.
    #[error("{0}")]
    Runtime(String),
}
