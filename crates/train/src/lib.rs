//! The loop around the multi-task network: it trains `mtgrasp-model`'s network from a TOML
//! configuration, checkpoints and resumes it exactly, validates it with `mtgrasp-eval`,
//! logs and plots every loss term, and runs the Cornell cross-validation protocol.
//!
//! It leaves the network, its targets, loss and decoding to `mtgrasp-model`, running a
//! trained network (validation included) to `mtgrasp-infer`, file formats,
//! splits and augmentation to `mtgrasp-data`, post-processing and drawing to
//! `mtgrasp-scene`, and metrics to `mtgrasp-eval`.
//!
//! # Use
//! - [`config::TrainConfig`]: the TOML file (data + split, model preset + overrides,
//!   optimiser, schedule, loop, augmentation, loss, post-processing); unknown keys are
//!   errors naming the key.
//! - [`trainer::train`]: one run; [`cv::train_cv`]: every fold of a k-fold split with the
//!   mean and spread.
//!
//! # A run folder
//! ```text
//! OUT/config.toml            the configuration used (model preset expanded)
//! OUT/split.tsv              the split (mtgrasp_data::split format)
//! OUT/metrics.csv            epoch, step, lr, images, loss_<term>..., val_<metric>..., seconds
//! OUT/curves.png             loss terms (log scale) and validation metrics over epochs
//! OUT/checkpoints/last/      model.safetensors, optimizer.bpk, param_ids.json, state.json
//! OUT/checkpoints/best/      model.safetensors, param_ids.json, state.json
//! ```
//! Every file is written atomically (temporary file, then rename), and a checkpoint folder
//! is replaced as one unit ([`checkpoint_dir`]). `metrics.csv` and `curves.png` are
//! rewritten after every epoch.
//!
//! # Decisions
//! - **Exact resume.** The data order of an epoch and each sample's augmentation are pure
//!   functions of (seed, epoch, position) ([`seeds`]), so the checkpoint's "RNG state" is the
//!   seed and the position; a run stopped anywhere (Ctrl-C between two steps, or
//!   `checkpoint_every_steps`) and resumed ends with the same weights and losses as one run
//!   straight through (tested to 1e-4). The optimiser state is burn's `OptimizerRecord`,
//!   keyed by parameter ids, which safetensors does not keep: a checkpoint stores them
//!   ([`param_ids`]) and gives them back to the reloaded network. Batch norm's newest running
//!   statistics are folded in before saving (burn keeps them aside until the next forward).
//! - **Initial weights** come from burn's default initialisers with the device seeded from
//!   the run's seed (burn's generator is process-wide).
//! - **Resume checks**: same model configuration (the weights file refuses another, naming
//!   the fields), optimiser kind, seed, batch size and split; more epochs are allowed.
//!   A new run refuses an output folder that already holds one.
//! - **Schedule**: the paper's step schedule (lr halved every 30 epochs) by default, a
//!   function of the epoch ([`schedule`]).
//! - **Optimiser**: burn's SGD with momentum 0.9 and *dampening 0* (PyTorch's SGD; burn's
//!   own default is 0.1), weight decay 5e-4 (YOLOv3's; the paper gives none), optional
//!   gradient-norm clipping; or Adam (epsilon 1e-8).
//! - **Validation** runs on the split's test fold after every `validate_every` epochs and
//!   after the last: Cornell rectangle accuracy for a GD-only network (always scoring the
//!   best grasp, whatever its score), mAPg (plus OD mAP and relation OR / OP / IA) for the
//!   multi-task one. Validation images are not augmented; a Cornell crop is centred on the
//!   labelled grasps as in training (the field's protocol; `predict` centres it on the
//!   image). `checkpoints/best` keeps the best epoch, but `train-cv` reports the *final*
//!   network's score per fold (no model selection on the test fold), the best beside it.
//! - **Data loading**: decoded images are cached in memory (`cache_images`), each batch's
//!   images are augmented and resampled in parallel (rayon), and `prefetch` batches are
//!   prepared ahead on a background thread.
//! - **Loss terms** are logged separately, the means per batch over an epoch; heads the
//!   network does not have are left out (GD-only networks log `gd_*` only).
//! - **Paths** in a config are relative to the current folder.
//! - **Ctrl-C** (the CLI sets [`trainer::TrainOptions::stop`]) stops after the current step,
//!   saves `last` and prints how to resume.

pub mod baseline;
pub mod checkpoint;
pub mod checkpoint_dir;
pub mod config;
pub mod curves;
pub mod cv;
mod error;
pub mod fused_adam;
pub mod history;
pub mod optim;
pub mod param_ids;
pub mod pipeline;
pub mod schedule;
pub mod seeds;
pub mod step_profile;
pub mod step_timing;
pub mod trainer;
pub mod validate;

pub use error::TrainError;
