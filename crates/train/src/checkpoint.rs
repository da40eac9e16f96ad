//! Checkpoints: everything a run needs to continue exactly where it stopped.
//!
//! A checkpoint is a folder (replaced as one unit, see [`crate::checkpoint_dir`]) holding
//! - `model.safetensors`: the network with its configuration in the metadata (the model
//!   crate's format, loadable by `mtgrasp predict`);
//! - `optimizer.bpk`: the optimiser state (momentum or Adam moments per parameter), in
//!   burn's burnpack format ([`burn::optim::OptimizerRecord`]); only in `last`;
//! - `param_ids.json`: the parameters' ids, which the optimiser state is keyed by
//!   ([`crate::param_ids`]);
//! - `state.json`: the [`RunState`]: epoch, step, position in the epoch, seed (the data
//!   order and augmentation are functions of seed and position, see [`crate::seeds`]),
//!   the schedule's learning rate, the partial sums of an interrupted epoch, the metrics
//!   history and the best validation so far.
//!
//! Every file is written atomically. A run folder holds `checkpoints/last` (after every
//! epoch, on Ctrl-C, and every `checkpoint_every_steps`) and `checkpoints/best` (the
//! network of the best validation so far).

use crate::TrainError;
use crate::checkpoint_dir::{existing, replace_dir};
use crate::history::EpochRecord;
use crate::param_ids::ParamIds;
use burn::optim::{ModuleOptimizer, OptimizerRecord};
use burn::tensor::Bytes;
use mtgrasp_data::atomic::write_atomic_bytes;
use mtgrasp_model::{Device, ModelConfig, MultiTaskNet};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The `format` of [`RunState`] files written by this version.
pub const STATE_FORMAT: &str = "mtgrasp-run-1";
/// The network's file inside a checkpoint folder (the layout `mtgrasp-infer` resolves).
pub use mtgrasp_infer::weights::{MODEL_FILE, checkpoint_dir};
/// Optimiser state file.
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";
/// Parameter ids file.
pub const PARAM_IDS_FILE: &str = "param_ids.json";
/// Run state file.
pub const STATE_FILE: &str = "state.json";

/// The best validation so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Best {
    /// Metric name (`cornell_accuracy`, `map_g`).
    pub metric: String,
    /// Its value.
    pub value: f64,
    /// The epoch that reached it (1-based count of finished epochs).
    pub epoch: u32,
}

/// Loss sums of the epoch in progress (so that an epoch interrupted and resumed logs
/// the same means as one run straight through).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpochProgress {
    /// Sum over the finished batches of each loss term, in logging order.
    pub sums: Vec<(String, f64)>,
    /// Batches finished.
    pub batches: usize,
    /// Images seen.
    pub images: usize,
    /// Training seconds spent in this epoch so far.
    pub seconds: f64,
}

impl EpochProgress {
    /// Adds one batch's loss terms.
    pub fn add(&mut self, terms: &[(String, f64)], images: usize) {
        for (name, v) in terms {
            match self.sums.iter_mut().find(|(n, _)| n == name) {
                Some((_, s)) => *s += v,
                None => self.sums.push((name.clone(), *v)),
            }
        }
        self.batches += 1;
        self.images += images;
    }

    /// Mean per batch of each term.
    pub fn means(&self) -> Vec<(String, f64)> {
        let n = self.batches.max(1) as f64;
        self.sums.iter().map(|(k, s)| (k.clone(), s / n)).collect()
    }
}

/// Where a run stands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// [`STATE_FORMAT`].
    pub format: String,
    /// Epochs finished.
    pub epochs_done: u32,
    /// Batches already trained of epoch `epochs_done` (non-zero only for a checkpoint
    /// taken within an epoch).
    pub batches_done: usize,
    /// Optimiser steps taken.
    pub step: u64,
    /// The run's seed.
    pub seed: u64,
    /// Images per batch (the data order depends on it).
    pub batch: usize,
    /// The optimiser (`sgd` / `adam`), which the saved state belongs to.
    pub optimizer: String,
    /// The learning rate of the epoch in progress (or of the next one).
    pub lr: f64,
    /// Sums of the epoch in progress.
    pub progress: EpochProgress,
    /// One record per finished epoch.
    pub history: Vec<EpochRecord>,
    /// The best validation so far.
    pub best: Option<Best>,
    /// Training image ids, in split order (a resume must see the same).
    pub train_ids: Vec<String>,
    /// Validation image ids.
    pub test_ids: Vec<String>,
    /// Wall-clock seconds of the run so far (all sessions).
    pub elapsed_seconds: f64,
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> TrainError + '_ {
    move |e| TrainError::file(path, e.to_string())
}

fn to_json<T: Serialize>(v: &T, path: &Path) -> Result<Vec<u8>, TrainError> {
    serde_json::to_vec_pretty(v).map_err(|e| TrainError::file(path, e.to_string()))
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, TrainError> {
    let bytes = mtgrasp_data::bounded::read_limited(path, mtgrasp_data::bounded::MAX_TEXT_BYTES)?;
    serde_json::from_slice(&bytes)
        .map_err(|e| TrainError::file(path, format!("not a valid file: {e}")))
}

/// burn writes the optimiser record's tensors in the order of a hash map, which changes
/// from run to run; the same record with its tensors sorted by name (scalars and metadata
/// are sorted maps already) gives the same bytes for the same state. The format is
/// burn's own burnpack, read back by [`load_checkpoint`] unchanged.
fn canonical_optimizer_bytes(bytes: burn::tensor::Bytes) -> Result<Vec<u8>, String> {
    let reader = burn_pack::Reader::from_bytes(bytes).map_err(|e| format!("{e:?}"))?;
    let scalars = reader.scalars().clone();
    let metadata = reader.metadata().clone();
    let mut tensors = reader.into_tensors().map_err(|e| format!("{e:?}"))?;
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut writer = burn_pack::Writer::new(tensors);
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    Ok(writer.into_bytes().map_err(|e| format!("{e:?}"))?.to_vec())
}

/// Writes a checkpoint into `dir` (replacing it as a unit). `optimizer`: also save the
/// optimiser state (the `last` checkpoint).
pub fn save_checkpoint(
    dir: &Path,
    net: &MultiTaskNet,
    optimizer: Option<&ModuleOptimizer>,
    state: &RunState,
) -> Result<(), TrainError> {
    let epoch = state.epochs_done.to_string();
    let step = state.step.to_string();
    let model_bytes = net.to_safetensors_bytes(&[("epoch", &epoch), ("step", &step)])?;
    let optim_bytes = match optimizer {
        Some(o) => {
            let bad = |e: String| TrainError::file(&dir.join(OPTIMIZER_FILE), e);
            let bytes = o
                .to_record()
                .into_bytes()
                .map_err(|e| bad(format!("{e:?}")))?;
            Some(canonical_optimizer_bytes(bytes).map_err(bad)?)
        }
        None => None,
    };
    let ids = to_json(&ParamIds::of(net), &dir.join(PARAM_IDS_FILE))?;
    let state_json = to_json(state, &dir.join(STATE_FILE))?;
    let write = |d: &Path, name: &str, bytes: &[u8]| -> Result<(), TrainError> {
        write_atomic_bytes(&d.join(name), bytes).map_err(TrainError::from)
    };
    replace_dir(dir, |tmp: &Path| {
        write(tmp, MODEL_FILE, &model_bytes)?;
        if let Some(b) = &optim_bytes {
            write(tmp, OPTIMIZER_FILE, b)?;
        }
        write(tmp, PARAM_IDS_FILE, &ids)?;
        // The state last: a folder with a state file is complete.
        write(tmp, STATE_FILE, &state_json)
    })
}

/// A checkpoint read back.
pub struct Restored {
    /// The network, with the parameter ids its optimiser state refers to.
    pub net: MultiTaskNet,
    /// The optimiser, its state restored.
    pub optimizer: ModuleOptimizer,
    /// Where the run stands.
    pub state: RunState,
    /// The folder it was read from.
    pub dir: PathBuf,
}

/// Reads the run state of checkpoint folder `dir` (or of its `.old` twin after a crash).
pub fn read_state(dir: &Path) -> Result<(RunState, PathBuf), TrainError> {
    let found = existing(dir).ok_or_else(|| TrainError::file(dir, "no checkpoint here"))?;
    let state: RunState = read_json(&found.join(STATE_FILE))?;
    if state.format != STATE_FORMAT {
        return Err(TrainError::file(
            &found.join(STATE_FILE),
            format!(
                "format {:?}, this version reads {STATE_FORMAT:?}",
                state.format
            ),
        ));
    }
    Ok((state, found))
}

/// Restores checkpoint `dir` for a network of configuration `model` on `device`, with the
/// state put into `fresh_optimizer` (built from the run's configuration).
pub fn load_checkpoint(
    dir: &Path,
    model: &ModelConfig,
    device: &Device,
    fresh_optimizer: ModuleOptimizer,
) -> Result<Restored, TrainError> {
    let (state, found) = read_state(dir)?;
    let net = MultiTaskNet::load_expecting(&found.join(MODEL_FILE), model, device)?;
    let ids_path = found.join(PARAM_IDS_FILE);
    let ids: ParamIds = read_json(&ids_path)?;
    let net = ids.apply(net).map_err(|m| TrainError::file(&ids_path, m))?;
    let optim_path = found.join(OPTIMIZER_FILE);
    let bytes = std::fs::read(&optim_path).map_err(io_err(&optim_path))?;
    let record = OptimizerRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| {
        TrainError::file(&optim_path, format!("not a valid optimiser state: {e:?}"))
    })?;
    let optimizer = fresh_optimizer.load_record(record);
    Ok(Restored {
        net,
        optimizer,
        state,
        dir: found,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::OptimConfig;
    use crate::optim::build_optimizer;
    use burn::module::Module;
    use burn::optim::GradientsParams;
    use burn::tensor::{Distribution, Tensor};
    use mtgrasp_model::{InputMode, MultiTaskNet};

    fn state() -> RunState {
        RunState {
            format: STATE_FORMAT.into(),
            epochs_done: 1,
            batches_done: 2,
            step: 7,
            seed: 3,
            batch: 2,
            optimizer: "adam".into(),
            lr: 1e-3,
            progress: EpochProgress::default(),
            history: vec![],
            best: None,
            train_ids: vec!["a".into()],
            test_ids: vec!["b".into()],
            elapsed_seconds: 1.5,
        }
    }

    /// Every GD output value of an inference pass on `x`.
    fn outputs(net: &MultiTaskNet, x: &Tensor<4>) -> Vec<f32> {
        let plain = x.clone().to_device(&x.device().without_autodiff());
        let out = net.valid().forward(plain).unwrap();
        out.gd
            .iter()
            .flat_map(|t| t.clone().into_data().iter::<f32>().collect::<Vec<_>>())
            .collect()
    }

    #[test]
    fn round_trip_gives_identical_outputs_and_optimiser_steps() {
        let device = Device::flex().autodiff();
        let cfg = ModelConfig::tiny_cornell(64, InputMode::Rgb);
        let mut net = MultiTaskNet::new(&cfg, &device).unwrap();
        let adam = OptimConfig::Adam {
            lr: 1e-2,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            weight_decay: 0.0,
            clip_norm: None,
            fused: true,
        };
        let mut optim = build_optimizer(&adam);
        let x = Tensor::<4>::random([2, 3, 64, 64], Distribution::Uniform(0.0, 1.0), &device);
        let step = |net: MultiTaskNet, optim: &mut ModuleOptimizer| {
            let out = net.forward(x.clone()).unwrap();
            let l = out.gd[0].clone().powf_scalar(2.0).mean() + out.gd[1].clone().mean();
            let grads = GradientsParams::from_grads(l.backward(), &net);
            optim.step(1e-2, net, grads)
        };
        for _ in 0..2 {
            net = step(net, &mut optim);
        }
        let dir = tempfile::tempdir().unwrap();
        let ck = dir.path().join("last");
        save_checkpoint(&ck, &net, Some(&optim), &state()).unwrap();
        let r = load_checkpoint(&ck, &cfg, &device, build_optimizer(&adam)).unwrap();
        assert_eq!(r.state, state());
        assert_eq!(
            outputs(&net, &x),
            outputs(&r.net, &x),
            "identical outputs after reload"
        );
        // One more step on each: the restored Adam moments give the same update.
        let a = step(net, &mut optim);
        let mut restored = r.optimizer;
        let b = step(r.net, &mut restored);
        let (oa, ob) = (outputs(&a, &x), outputs(&b, &x));
        for (u, v) in oa.iter().zip(&ob) {
            assert!((u - v).abs() <= 1e-5 * (1.0 + u.abs()), "{u} vs {v}");
        }
        // A checkpoint without an optimiser (`best`) is refused for resuming, by file name.
        let best = dir.path().join("best");
        save_checkpoint(&best, &a, None, &state()).unwrap();
        let e = load_checkpoint(&best, &cfg, &device, build_optimizer(&adam))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(OPTIMIZER_FILE), "{e}");
        // Another configuration is refused, naming the field.
        let mut other = cfg.clone();
        other.input.size = 96;
        let e = load_checkpoint(&ck, &other, &device, build_optimizer(&adam))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("input.size"), "{e}");
    }
}
