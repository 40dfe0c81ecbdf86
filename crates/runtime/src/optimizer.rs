//! The optimizer a config describes (`[train]`): Adam as the reference runs it.

use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, ModuleOptimizer};

use crate::config::ExperimentConfig;

/// Adam's epsilon, torch.optim.Adam's default (Burn's default is 1e-5).
pub const ADAM_EPSILON: f32 = 1e-8;

/// Adam as torch.optim.Adam(lr, betas, weight_decay): L2 decay added to the gradient.
pub fn optimizer(config: &ExperimentConfig) -> ModuleOptimizer {
    let t = &config.train;
    AdamConfig::new()
        .with_beta_1(t.betas[0] as f32)
        .with_beta_2(t.betas[1] as f32)
        .with_epsilon(ADAM_EPSILON)
        .with_weight_decay(Some(WeightDecayConfig::new(t.weight_decay as f32)))
        .init()
}
