//! Adam as one pass over memory (issue #25: burn's Adam was a fifth of a training step).
//!
//! burn's [`burn::optim::Adam`] updates a parameter with about fifteen tensor operations
//! (weight decay, both moments, the bias corrections, the square root, the division, the
//! step), each a pass over the tensor's memory that writes a new tensor. This optimiser
//! reads the parameter, its gradient and both moments once and writes the three results
//! once, in one loop, with burn's formula in burn's order of operations:
//!
//! ```text
//! g  = grad + weight_decay * w                 (burn's WeightDecay, when set)
//! m  = beta_1 * m + (1 - beta_1) * g            (first step: (1 - beta_1) * g)
//! v  = beta_2 * v + (1 - beta_2) * g^2          (first step: (1 - beta_2) * g^2)
//! t += 1
//! c2 = sqrt(1 - beta_2^t), f = c2 / (1 - beta_1^t)
//! w  = w - lr * (m * f) / (sqrt(v) + epsilon * c2)
//! ```
//!
//! Its state is burn's [`AdamState`] itself, so checkpoints written with either optimiser
//! resume with the other. amsgrad is not offered (the configuration has no switch for it).
//! Written by hand because no crate offers a fused optimiser step for burn's tensors.

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::tensor::{Device, Tensor, TensorData};

/// Adam with burn's defaults' meaning (`epsilon` added to `sqrt(v)` after the bias
/// correction, L2 weight decay added to the gradient).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedAdam {
    /// First-moment decay.
    pub beta_1: f32,
    /// Second-moment decay.
    pub beta_2: f32,
    /// Numerical floor.
    pub epsilon: f32,
    /// L2 penalty added to the gradient (`None`: none).
    pub weight_decay: Option<f32>,
}

impl FusedAdam {
    /// The optimiser for a module, gradient clipping as burn's (`GradientClippingConfig`).
    pub fn init(self, clip_norm: Option<f32>) -> ModuleOptimizer {
        let mut optim = ModuleOptimizer::from(self);
        if let Some(c) = clip_norm {
            optim = optim.with_grad_clipping(GradientClippingConfig::Norm(c).init());
        }
        optim
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("an f32 tensor")
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let device = tensor.device();
        let shape = tensor.shape();
        let mut w = values(tensor);
        let g = values(grad);
        let (time, mut m, mut v) = match state {
            Some(s) => (
                s.momentum.time + 1,
                Some(values(s.momentum.moment_1)),
                Some(values(s.momentum.moment_2)),
            ),
            None => (1, None, None),
        };
        let (b1, b2) = (self.beta_1, self.beta_2);
        let (f1, f2) = (1.0 - b1, 1.0 - b2);
        let c2 = (1.0 - b2.powi(time as i32)).sqrt();
        let factor = c2 / (1.0 - b1.powi(time as i32));
        let floor = self.epsilon * c2;
        let lr = lr as f32;
        let n = w.len();
        let mut m_new = m.take().unwrap_or_else(|| vec![0.0; n]);
        let mut v_new = v.take().unwrap_or_else(|| vec![0.0; n]);
        let first = time == 1;
        for i in 0..n {
            let gi = match self.weight_decay {
                Some(p) => w[i] * p + g[i],
                None => g[i],
            };
            let (mi, vi) = if first {
                (gi * f1, gi * gi * f2)
            } else {
                (m_new[i] * b1 + gi * f1, v_new[i] * b2 + gi * gi * f2)
            };
            m_new[i] = mi;
            v_new[i] = vi;
            let step = (mi * factor) / (vi.sqrt() + floor);
            w[i] -= step * lr;
        }
        let make = |v: Vec<f32>, device: &Device| {
            Tensor::<D>::from_data(TensorData::new(v, shape.clone()), device)
        };
        let momentum = AdaptiveMomentumState::new(time, make(m_new, &device), make(v_new, &device));
        (make(w, &device), Some(AdamState::new(momentum)))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::step_timing::{bench_values, surrogate_loss};
    use burn::optim::decay::WeightDecayConfig;
    use burn::optim::{AdamConfig, GradientsParams};
    use mtgrasp_model::testing::seeded_net;
    use mtgrasp_model::{Device as ModelDevice, ModelConfig, MultiTaskNet};

    fn adam(wd: Option<f32>) -> (ModuleOptimizer, ModuleOptimizer) {
        let burn = AdamConfig::new()
            .with_epsilon(1e-8)
            .with_weight_decay(wd.map(WeightDecayConfig::new))
            .init();
        let fused = FusedAdam {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-8,
            weight_decay: wd,
        }
        .init(None);
        (burn, fused)
    }

    /// `steps` training steps of a tiny multi-task network from a fixed start.
    fn train(net: MultiTaskNet, optim: &mut ModuleOptimizer, steps: usize) -> MultiTaskNet {
        let mut net = net;
        let dev = ModelDevice::flex().autodiff();
        for k in 0..steps {
            let mut x = bench_values(2 * 3 * 64 * 64);
            x.iter_mut().for_each(|v| *v *= 1.0 + k as f32 * 0.1);
            let x = Tensor::from_data(TensorData::new(x, [2, 3, 64, 64]), &dev);
            let loss = surrogate_loss(&net.forward(x).unwrap()).unwrap();
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(1e-3, net, grads);
        }
        net
    }

    /// A network drawn from `seed` alone, on flex with autodiff.
    fn start(cfg: &ModelConfig, seed: u64, dir: &std::path::Path) -> MultiTaskNet {
        let p = dir.join(format!("start-{seed}.safetensors"));
        seeded_net(cfg, &ModelDevice::flex(), seed)
            .unwrap()
            .save(&p)
            .unwrap();
        MultiTaskNet::load(&p, &ModelDevice::flex().autodiff()).unwrap()
    }

    fn bytes(net: &MultiTaskNet, dir: &std::path::Path, name: &str) -> Vec<u8> {
        let p = dir.join(name);
        net.save(&p).unwrap();
        std::fs::read(p).unwrap()
    }

    /// The fused step is burn's Adam to the bit, with and without weight decay, over
    /// several steps (so that the moments' update is checked too).
    #[test]
    fn fused_adam_is_burns_adam_to_the_bit() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES);
        for wd in [None, Some(5e-4)] {
            let start = start(&cfg, 11, dir.path());
            let (mut burn, mut fused) = adam(wd);
            let a = train(start.clone(), &mut burn, 3);
            let b = train(start, &mut fused, 3);
            assert_eq!(
                bytes(&a, dir.path(), "burn.safetensors"),
                bytes(&b, dir.path(), "fused.safetensors"),
                "weight decay {wd:?}"
            );
        }
    }

    /// A state written by burn's Adam continues in the fused one (and the other way)
    /// exactly as it would have in burn's: the two share burn's AdamState record.
    #[test]
    fn states_move_between_the_two() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES);
        let (mut burn, _) = adam(Some(5e-4));
        let mid = train(start(&cfg, 12, dir.path()), &mut burn, 2);
        let record = burn.into_bytes().unwrap();
        let (mut burn_again, fused) = adam(Some(5e-4));
        burn_again = burn_again.from_bytes(record.clone()).unwrap();
        let mut fused = fused.from_bytes(record).unwrap();
        let a = train(mid.clone(), &mut burn_again, 2);
        let b = train(mid.clone(), &mut fused, 2);
        let a = bytes(&a, dir.path(), "a.safetensors");
        assert_eq!(a, bytes(&b, dir.path(), "b.safetensors"));
        // The state was really carried over: a fresh optimiser goes elsewhere.
        let (mut fresh, _) = adam(Some(5e-4));
        let c = train(mid, &mut fresh, 2);
        assert_ne!(a, bytes(&c, dir.path(), "c.safetensors"));
        // And back: the fused optimiser's record loads into burn's.
        let back = fused.into_bytes().unwrap();
        assert!(adam(None).0.from_bytes(back).is_ok());
    }
}
