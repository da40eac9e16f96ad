//! The time of one training step, for `mtgrasp bench`'s comparison with PyTorch.
//!
//! The step is forward, a surrogate loss (the sum over head outputs of the mean squared
//! output: the same in `benches/torch_twin.py`, so both frameworks do the same work; the
//! real loss's target assignment is data preparation and costs little beside the
//! backward pass), backward, and an Adam update (lr 1e-3).

use crate::TrainError;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::TensorData;
use mtgrasp_model::{Device, HeadOutputs, ModelConfig, MultiTaskNet, Tensor};
use std::time::{Duration, Instant};

/// The benchmarks' input: `n` values in [0, 1), deterministic (no generator to seed, the
/// same in every path that is timed).
pub fn bench_values(n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
        .collect()
}

/// The benchmarks' loss: the sum over head outputs of the mean squared output (the same
/// in `benches/torch_twin.py`).
pub fn surrogate_loss(out: &HeadOutputs) -> Result<Tensor<1>, TrainError> {
    out.od
        .iter()
        .chain(&out.gd)
        .map(|o| o.clone().powi_scalar(2).mean())
        .reduce(|a, b| a + b)
        .ok_or_else(|| TrainError::Run("the network has no outputs".into()))
}

/// The Adam of a timed training step: burn's, or the fused one
/// ([`crate::fused_adam::FusedAdam`], the same numbers to the bit), both at burn's
/// defaults (betas 0.9 / 0.999, epsilon 1e-5, no weight decay).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepAdam {
    /// `burn::optim::Adam`.
    Burn,
    /// One pass over memory a parameter.
    Fused,
}

impl StepAdam {
    /// A fresh optimiser.
    pub fn optimizer(self) -> ModuleOptimizer {
        match self {
            Self::Burn => AdamConfig::new().init(),
            Self::Fused => crate::fused_adam::FusedAdam {
                beta_1: 0.9,
                beta_2: 0.999,
                epsilon: 1e-5,
                weight_decay: None,
            }
            .init(None),
        }
    }
}

/// What a timed training step starts from: `device` with autodiff, seeded 0, a fresh
/// network of `cfg` on it and `adam`.
pub(crate) fn fresh_training(
    device: &Device,
    cfg: &ModelConfig,
    adam: StepAdam,
) -> Result<(Device, MultiTaskNet, ModuleOptimizer), TrainError> {
    let device = device.clone().autodiff();
    device.seed(0);
    let net = MultiTaskNet::new(cfg, &device)?;
    Ok((device, net, adam.optimizer()))
}

/// Times `runs` training steps of a fresh network of `cfg` at batch `batch` and input side
/// `size` (after `warmup` untimed steps) on `device` (flex: burn's CPU backend, eager) with
/// autodiff, the optimiser `adam`. Each step ends with a device synchronisation, so that a GPU backend's queued
/// work is inside the step's time.
pub fn time_train_steps(
    device: &Device,
    cfg: &ModelConfig,
    batch: usize,
    size: usize,
    warmup: usize,
    runs: usize,
    adam: StepAdam,
) -> Result<Vec<Duration>, TrainError> {
    let (device, mut net, mut optim) = fresh_training(device, cfg, adam)?;
    let c = cfg.input.mode.channels();
    let values = bench_values(batch * c * size * size);
    let mut times = Vec::with_capacity(runs);
    for i in 0..warmup + runs {
        let t = Instant::now();
        let x = Tensor::from_data(
            TensorData::new(values.clone(), [batch, c, size, size]),
            &device,
        );
        let loss = surrogate_loss(&net.forward(x)?)?;
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        net = optim.step(1e-3, net, grads);
        device
            .sync()
            .map_err(|e| TrainError::Run(format!("the device failed: {e:?}")))?;
        if i >= warmup {
            times.push(t.elapsed());
        }
    }
    Ok(times)
}
