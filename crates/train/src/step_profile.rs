//! Where a training step's time goes, for `mtgrasp bench`: the step's phases (forward,
//! loss, backward, gradient collection, optimiser) and, layer kind by layer kind, the
//! forward and backward time of every operation of the network.
//!
//! The step is [`crate::step_timing`]'s (the surrogate loss that `benches/torch_twin.py`
//! uses too, Adam at lr 1e-3). The layer table runs each operation of the forward pass
//! ([`mtgrasp_model::layer_walk`]) on its own: its inputs detached and made leaves that
//! require gradients (all but the network's input, which needs none in training either),
//! the operation timed, then the backward pass of the sum of its output timed, which
//! computes its input gradients and its parameters' gradients (a convolution's weight
//! gradient, batch norm's gamma and beta). The sum's own backward (one fill of the output's
//! size) is inside each backward time. Burn's CPU backend is eager, so an operation's time
//! ends when it returns; every timed piece ends with a device synchronisation, so that a
//! GPU backend's queued work is inside it too.
//!
//! What the table leaves out, the difference between the step and the table's total: the
//! loss, the optimiser, and what the autodiff graph of the whole network costs beyond its
//! operations one by one.

use crate::TrainError;
use crate::step_timing::{StepAdam, bench_values, fresh_training, surrogate_loss};
use burn::optim::GradientsParams;
use burn::tensor::TensorData;
use mtgrasp_model::layer_walk::{LayerHook, walk};
use mtgrasp_model::{Device, ModelConfig, Tensor};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Forward and backward time of one layer kind, summed over its operations in one step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LayerTimes {
    /// Forward time (on the autodiff device: the graph is recorded too).
    pub forward: Duration,
    /// Backward time: input gradients and parameter gradients.
    pub backward: Duration,
    /// Operations of this kind in the network.
    pub calls: usize,
}

/// A training step's phases, each the mean over the timed steps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepPhases {
    /// The network's forward pass.
    pub forward: Duration,
    /// The surrogate loss.
    pub loss: Duration,
    /// `loss.backward()`.
    pub backward: Duration,
    /// Collecting the parameters' gradients (`GradientsParams::from_grads`).
    pub gradients: Duration,
    /// The Adam update.
    pub optimizer: Duration,
}

impl StepPhases {
    /// The whole step.
    pub fn total(&self) -> Duration {
        self.forward + self.loss + self.backward + self.gradients + self.optimizer
    }
}

/// The profile of one training step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepProfile {
    /// Layer kind -> its times in one step (mean over the timed steps).
    pub layers: BTreeMap<String, LayerTimes>,
    /// The whole step's phases.
    pub phases: StepPhases,
}

impl StepProfile {
    /// Forward plus backward of every layer kind.
    pub fn layers_total(&self) -> Duration {
        self.layers.values().map(|t| t.forward + t.backward).sum()
    }

    /// The profile as two Markdown tables: the step's phases, then the layer kinds by
    /// forward + backward time, largest first, with their shares of the layers' total.
    pub fn markdown(&self) -> String {
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let p = &self.phases;
        let total = ms(p.total()).max(f64::MIN_POSITIVE);
        let mut s = String::from("| phase of the step | ms | share |\n|---|---|---|\n");
        for (name, d) in [
            ("forward", p.forward),
            ("loss", p.loss),
            ("backward", p.backward),
            ("gradients collected", p.gradients),
            ("optimiser (Adam)", p.optimizer),
        ] {
            s += &format!(
                "| {name} | {:.1} | {:.1} % |\n",
                ms(d),
                100.0 * ms(d) / total
            );
        }
        s += &format!("| **step** | **{total:.1}** | 100 % |\n\n");
        let layers = ms(self.layers_total()).max(f64::MIN_POSITIVE);
        s += "| layer kind | ops | forward ms | backward ms | backward / forward | share of the layers |\n";
        s += "|---|---|---|---|---|---|\n";
        let mut kinds: Vec<_> = self.layers.iter().collect();
        kinds.sort_by_key(|k| std::cmp::Reverse(k.1.forward + k.1.backward));
        for (k, t) in kinds {
            let (f, b) = (ms(t.forward), ms(t.backward));
            s += &format!(
                "| {k} | {} | {f:.1} | {b:.1} | {:.1} | {:.1} % |\n",
                t.calls,
                b / f.max(1e-9),
                100.0 * (f + b) / layers
            );
        }
        s += &format!(
            "| **layers one by one** | | | | | **{layers:.1} ms** ({:.0} % of the step) |\n",
            100.0 * layers / total
        );
        s
    }
}

fn sync(device: &Device) -> Result<(), TrainError> {
    device
        .sync()
        .map_err(|e| TrainError::Run(format!("the device failed: {e:?}")))
}

/// Times each operation on leaves of its inputs, forward then backward.
struct Isolated {
    device: Device,
    layers: BTreeMap<String, LayerTimes>,
    first: bool,
    error: Option<TrainError>,
}

impl LayerHook for Isolated {
    fn layer(
        &mut self,
        kind: &str,
        inputs: Vec<Tensor<4>>,
        op: &dyn Fn(Vec<Tensor<4>>) -> Tensor<4>,
    ) -> Tensor<4> {
        let grad = !std::mem::replace(&mut self.first, false);
        let leaves: Vec<Tensor<4>> = inputs
            .into_iter()
            .map(|t| t.detach().set_require_grad(grad))
            .collect();
        let mut synced = |d: &Device| {
            if let Err(e) = sync(d) {
                self.error.get_or_insert(e);
            }
        };
        let t = Instant::now();
        let y = op(leaves);
        synced(&self.device);
        let forward = t.elapsed();
        let t = Instant::now();
        let grads = y.clone().sum().backward();
        synced(&self.device);
        let backward = t.elapsed();
        drop(grads);
        let e = self.layers.entry(kind.to_string()).or_default();
        e.forward += forward;
        e.backward += backward;
        e.calls += 1;
        y.detach()
    }
}

/// Profiles the training step of a fresh network of `cfg` at batch `batch` and input side
/// `size` on `device` (with autodiff): `warmup` untimed steps, then `runs` timed ones for
/// the phases and `runs` timed walks for the layer table (each a mean over its runs).
pub fn profile_train_step(
    device: &Device,
    cfg: &ModelConfig,
    batch: usize,
    size: usize,
    warmup: usize,
    runs: usize,
    adam: StepAdam,
) -> Result<StepProfile, TrainError> {
    if runs == 0 {
        return Err(TrainError::Run("profile at least one step".into()));
    }
    let (device, mut net, mut optim) = fresh_training(device, cfg, adam)?;
    let c = cfg.input.mode.channels();
    let values = bench_values(batch * c * size * size);
    let input = || {
        Tensor::from_data(
            TensorData::new(values.clone(), [batch, c, size, size]),
            &device,
        )
    };

    let mut phases = [Duration::ZERO; 5];
    for i in 0..warmup + runs {
        let mut marks = [Duration::ZERO; 5];
        let x = input();
        sync(&device)?;
        let t = Instant::now();
        let out = net.forward(x)?;
        sync(&device)?;
        marks[0] = t.elapsed();
        let t = Instant::now();
        let loss = surrogate_loss(&out)?;
        sync(&device)?;
        marks[1] = t.elapsed();
        let t = Instant::now();
        let grads = loss.backward();
        sync(&device)?;
        marks[2] = t.elapsed();
        let t = Instant::now();
        let grads = GradientsParams::from_grads(grads, &net);
        sync(&device)?;
        marks[3] = t.elapsed();
        let t = Instant::now();
        net = optim.step(1e-3, net, grads);
        sync(&device)?;
        marks[4] = t.elapsed();
        if i >= warmup {
            for (p, m) in phases.iter_mut().zip(marks) {
                *p += m;
            }
        }
    }
    let n = runs as u32;
    let phases = StepPhases {
        forward: phases[0] / n,
        loss: phases[1] / n,
        backward: phases[2] / n,
        gradients: phases[3] / n,
        optimizer: phases[4] / n,
    };

    let mut hook = Isolated {
        device: device.clone(),
        layers: BTreeMap::new(),
        first: true,
        error: None,
    };
    for i in 0..warmup.min(1) + runs {
        if i == warmup.min(1) {
            hook.layers.clear();
        }
        hook.first = true;
        let _ = walk(&net, input(), &mut hook);
        if let Some(e) = hook.error.take() {
            return Err(e);
        }
    }
    let layers = hook
        .layers
        .into_iter()
        .map(|(k, t)| {
            (
                k,
                LayerTimes {
                    forward: t.forward / n,
                    backward: t.backward / n,
                    calls: t.calls / runs,
                },
            )
        })
        .collect();
    Ok(StepProfile { layers, phases })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tiny_networks_step_profile_names_every_layer_kind_and_counts_its_calls() {
        let cfg = ModelConfig::tiny_vmrd(64, &["box", "cup"]);
        let p = profile_train_step(&Device::flex(), &cfg, 1, 64, 0, 2, StepAdam::Fused).unwrap();
        // tiny_vmrd: a stem + 5 stages (down + 1 residual block of 2 convs) = 16 conv-bn-leaky
        // blocks in the backbone, then the neck and heads
        let bn = p.layers["batch norm"];
        let leaky = p.layers["leaky ReLU"];
        assert_eq!(bn.calls, leaky.calls);
        assert_eq!(p.layers["residual add"].calls, 5);
        assert_eq!(p.layers["upsample x2"].calls, 2);
        assert_eq!(p.layers["concat"].calls, 2);
        let heads = p.layers["conv 1x1 + bias (head output)"].calls;
        assert_eq!(heads, cfg.neck_scales() + cfg.gd.scales.len());
        let convs: usize = p
            .layers
            .iter()
            .filter(|(k, _)| k.starts_with("conv") && !k.contains("head"))
            .map(|(_, t)| t.calls)
            .sum();
        assert_eq!(convs, bn.calls);
        assert!(p.layers.values().all(|t| t.backward > Duration::ZERO));
        assert!(p.phases.total() > Duration::ZERO);
        assert!(p.phases.backward > Duration::ZERO);
        let table = p.markdown();
        assert!(table.contains("| residual add | 5 |"), "{table}");
        assert!(table.contains("| **step** |"), "{table}");
    }

    #[test]
    fn no_runs_is_an_error() {
        let cfg = ModelConfig::tiny_vmrd(64, &["box"]);
        assert!(profile_train_step(&Device::flex(), &cfg, 1, 64, 0, 0, StepAdam::Burn).is_err());
    }
}
