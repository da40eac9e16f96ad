//! The speed bench's measurements (`mtgrasp bench` prints them): median / min / max of
//! runs ([`Stats`]), several paths timed taking turns so that a slow phase of a shared
//! machine falls on all of them alike ([`time_in_turn`]), the PyTorch twin's protocol
//! ([`TorchTwin`]), and burn's SGEMM rate ([`burn_sgemm_gflops`]). The command line only
//! sets up the paths and prints the table.
//!
//! Errors are `anyhow` and text: a measurement that fails is reported in its row, never
//! matched on.

mod sgemm;
mod stats;
mod torch_twin;

pub use sgemm::burn_sgemm_gflops;
pub use stats::{Stats, TimedPath, next_stats, time_in_turn};
pub use torch_twin::{TORCH_TWIN, TorchTwin, TwinOptions};
