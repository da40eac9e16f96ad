//! The burn optimiser a configuration asks for.

use crate::config::OptimConfig;
use burn::grad_clipping::GradientClippingConfig;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::momentum::MomentumConfig;
use burn::optim::{AdamConfig, ModuleOptimizer, SgdConfig};

/// Builds the optimiser of `cfg` (no state yet; see
/// [`ModuleOptimizer::load_record`] to restore one).
pub fn build_optimizer(cfg: &OptimConfig) -> ModuleOptimizer {
    let decay = |wd: f64| (wd > 0.0).then(|| WeightDecayConfig::new(wd as f32));
    let clip = |c: Option<f64>| c.map(|c| GradientClippingConfig::Norm(c as f32));
    match *cfg {
        OptimConfig::Sgd {
            momentum,
            dampening,
            nesterov,
            weight_decay,
            clip_norm,
            ..
        } => SgdConfig::new()
            .with_momentum((momentum > 0.0).then(|| {
                MomentumConfig::new()
                    .with_momentum(momentum)
                    .with_dampening(dampening)
                    .with_nesterov(nesterov)
            }))
            .with_weight_decay(decay(weight_decay))
            .with_gradient_clipping(clip(clip_norm))
            .init(),
        OptimConfig::Adam {
            beta1,
            beta2,
            epsilon,
            weight_decay,
            clip_norm,
            fused,
            ..
        } => {
            if fused {
                crate::fused_adam::FusedAdam {
                    beta_1: beta1 as f32,
                    beta_2: beta2 as f32,
                    epsilon: epsilon as f32,
                    weight_decay: (weight_decay > 0.0).then_some(weight_decay as f32),
                }
                .init(clip_norm.map(|c| c as f32))
            } else {
                // burn's own Adam (`optim.fused = false`).
                AdamConfig::new()
                    .with_beta_1(beta1 as f32)
                    .with_beta_2(beta2 as f32)
                    .with_epsilon(epsilon as f32)
                    .with_weight_decay(decay(weight_decay))
                    .with_grad_clipping(clip(clip_norm))
                    .init()
            }
        }
    }
}
