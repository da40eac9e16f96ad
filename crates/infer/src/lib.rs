//! Running a trained mtgrasp network, and nothing else: finding its weights, preparing an
//! image of any size for it, the forward pass, decoding, post-processing into a
//! [`mtgrasp_scene::Scene`], and the files around a prediction (image lists, depth files,
//! pictures, pick plans, the predictions file).
//!
//! It exists so that whatever runs a network (`mtgrasp predict`, training's validation, a
//! robot-side service) depends on inference only: this crate links burn without its
//! `autodiff` and `optim` features (`cargo tree -p mtgrasp-infer -e features | grep -ci
//! autodiff` prints 0). It leaves the network itself to `mtgrasp-model`, post-processing,
//! planning and drawing to `mtgrasp-scene`, file formats to `mtgrasp-data`, and training
//! to `mtgrasp-train`.
//!
//! # Use
//! ```no_run
//! use mtgrasp_infer::{Predictor, files::load_colour};
//! use mtgrasp_scene::{ConfidentView, PostprocessConfig, Target};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let device = mtgrasp_model::device_from_name("flex")?;
//! let (predictor, _file) =
//!     Predictor::load("runs/demo".as_ref(), device, PostprocessConfig::default())?;
//! let (rgb, _note) = load_colour("pile.jpg".as_ref())?;
//! let (scene, timings) = predictor.predict(&rgb, None)?;
//! let view = ConfidentView::new(&scene, 0.25)?; // what a robot acts on
//! let plan = view.plan("pile", &Target::Class("cup".into()), None)?;
//! println!("{} objects in {:?}; first pick {:?}", scene.objects.len(), timings.total(), plan.order.first());
//! # Ok(()) }
//! ```
//!
//! # Decisions
//! - `--weights` names a `.safetensors` file, a checkpoint folder or a training run's
//!   folder (its best checkpoint, else its last): [`weights::resolve_weights`]; left out,
//!   a built-in model of `models/` chosen by the input ([`builtin`]).
//! - An alpha channel is dropped with a note; a grey image is refused (the network was
//!   trained on colour); a depth image is required when the input mode uses depth and must
//!   have the colour image's size ([`files`], [`predict`]).
//! - The network time includes reading the outputs back (where a lazy backend finishes).
//! - The thresholds chosen for a network on validation piles travel with its weights as
//!   `calibration.toml` ([`calibration`]): loading applies its relation threshold, and
//!   [`Predictor::gates`] gives its gates to plan with.
//! - [`Backend::Ort`] (cargo feature `ort`) runs the same network exported to ONNX in
//!   ONNX Runtime; decoding and post-processing are shared.

pub mod builtin;
pub mod calibration;
mod error;
pub mod files;
pub mod predict;
mod predictor;
pub mod weights;

pub use builtin::BuiltinModel;
pub use calibration::Calibration;
pub use error::InferError;
pub use predictor::{Backend, Predictor, Timings};
