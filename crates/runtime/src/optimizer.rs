//! The optimizer a config describes (`[train]`): Adam as the reference runs it, its step on flex
//! one pass over memory (`model::ops::adam_step`), Burn's own Adam elsewhere.

use burn::optim::decay::WeightDecayConfig;
use burn::optim::{
    Adam, AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::tensor::{Device, Tensor};
use egopat3d_model::ops::{AdamStep, adam_step, routed};

use crate::config::ExperimentConfig;

/// Adam's epsilon, torch.optim.Adam's default (Burn's default is 1e-5).
pub const ADAM_EPSILON: f32 = 1e-8;

/// Adam as torch.optim.Adam(lr, betas, weight_decay): L2 decay added to the gradient.
pub fn optimizer(config: &ExperimentConfig) -> ModuleOptimizer {
    ModuleOptimizer::from(FusedAdam::new(
        config.train.betas,
        config.train.weight_decay,
    ))
}

/// Burn's Adam as torch.optim.Adam(betas, weight_decay) runs.
fn burn_adam(betas: [f64; 2], weight_decay: f64) -> AdamConfig {
    AdamConfig::new()
        .with_beta_1(betas[0] as f32)
        .with_beta_2(betas[1] as f32)
        .with_epsilon(ADAM_EPSILON)
        .with_weight_decay(Some(WeightDecayConfig::new(weight_decay as f32)))
}

/// Burn's Adam with its step on flex fused into one kernel: the same arithmetic and the same
/// state (`AdamState`), so checkpoints of either resume with the other.
#[derive(Clone)]
pub struct FusedAdam {
    /// Burn's Adam, for the tensors the kernel does not take.
    burn: Adam,
    /// β1 and β2.
    betas: [f32; 2],
    /// The L2 penalty added to the gradient.
    weight_decay: f32,
}

impl FusedAdam {
    /// Adam with these betas and L2 weight decay and [`ADAM_EPSILON`].
    pub fn new(betas: [f64; 2], weight_decay: f64) -> Self {
        FusedAdam {
            burn: burn_adam(betas, weight_decay).build(),
            betas: betas.map(|b| b as f32),
            weight_decay: weight_decay as f32,
        }
    }

    /// The kernel's step number `time` at learning rate `lr`.
    fn step_at(&self, lr: LearningRate, time: usize) -> AdamStep {
        AdamStep {
            lr: lr as f32,
            beta_1: self.betas[0],
            beta_2: self.betas[1],
            epsilon: ADAM_EPSILON,
            weight_decay: Some(self.weight_decay),
            time,
        }
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<AdamState<D>>,
    ) -> (Tensor<D>, Option<AdamState<D>>) {
        if !(routed(&tensor) && routed(&grad)) {
            return self.burn.step(lr, tensor, grad, state);
        }
        let (time, moments) = match state {
            Some(AdamState { momentum }) => (momentum.time, [momentum.moment_1, momentum.moment_2]),
            None => (0, [0, 1].map(|_| tensor.zeros_like())),
        };
        let (tensor, [moment_1, moment_2]) =
            adam_step(tensor, grad, moments, self.step_at(lr, time + 1));
        let momentum = AdaptiveMomentumState::new(time + 1, moment_1, moment_2);
        (tensor, Some(AdamState::new(momentum)))
    }

    fn to_device<const D: usize>(state: AdamState<D>, device: &Device) -> AdamState<D> {
        <Adam as Optimizer>::to_device(state, device)
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Module;
    use burn::nn::conv::{Conv2d, Conv2dConfig};
    use burn::nn::{Linear, LinearConfig};
    use burn::optim::GradientsParams;
    use burn::tensor::Distribution;

    use super::*;

    #[derive(Module, Debug)]
    struct Net {
        conv: Conv2d,
        linear: Linear,
    }

    const BETAS: [f64; 2] = [0.9, 0.999];
    const DECAY: f64 = 0.01;

    /// `steps` steps of `optim` on a fixed input, from `net`.
    fn train(mut net: Net, optim: &mut ModuleOptimizer, steps: usize, seed: u64) -> Net {
        let device = net.linear.weight.device();
        for s in 0..steps {
            device.seed(seed + s as u64);
            let x = Tensor::<4>::random([2, 3, 5, 5], Distribution::Normal(0.0, 1.0), &device);
            let y = net.linear.forward(net.conv.forward(x).flatten::<2>(1, 3));
            let grads = y.powi_scalar(2).mean().backward();
            let grads = GradientsParams::from_grads(grads, &net);
            net = optim.step(1e-2, net, grads);
        }
        net
    }

    fn values(net: &Net) -> Vec<f32> {
        [
            net.conv.weight.val().flatten::<1>(0, 3),
            net.linear.weight.val().flatten::<1>(0, 1),
            net.linear.bias.as_ref().unwrap().val(),
        ]
        .into_iter()
        .flat_map(|t| t.into_data().try_to_vec::<f32>().unwrap())
        .collect()
    }

    fn assert_close(ours: &Net, burns: &Net, what: &str) {
        let (a, b) = (values(ours), values(burns));
        assert_eq!(a.len(), b.len());
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-6 * y.abs().max(1.0),
                "{what}: value {i}: {x} vs {y}"
            );
        }
    }

    #[test]
    fn fused_steps_match_burns_adam_and_their_states_resume_each_other() {
        let device = Device::flex().autodiff();
        assert!(egopat3d_model::ops::routed(
            &Tensor::<1>::zeros([1], &device).inner()
        ));
        let start = Net {
            conv: Conv2dConfig::new([3, 4], [3, 3]).init(&device),
            linear: LinearConfig::new(4 * 9, 6).init(&device),
        };
        let fused = || ModuleOptimizer::from(FusedAdam::new(BETAS, DECAY));
        let burns = || burn_adam(BETAS, DECAY).init();
        let (mut ours, mut theirs) = (fused(), burns());
        let a = train(start.clone(), &mut ours, 4, 1);
        let b = train(start.clone(), &mut theirs, 4, 1);
        assert_close(&a, &b, "four steps");
        assert!(
            values(&a)
                .iter()
                .zip(values(&start))
                .any(|(x, y)| (x - y).abs() > 1e-3),
            "the steps move the parameters"
        );
        // A state saved by either optimizer continues in the other as in itself.
        let mut burn_from_fused = burns().load_record(ours.to_record());
        let mut fused_from_burn = fused().load_record(theirs.to_record());
        let c = train(a.clone(), &mut burn_from_fused, 2, 10);
        let d = train(b.clone(), &mut fused_from_burn, 2, 10);
        let e = train(a, &mut ours, 2, 10);
        assert_close(&c, &e, "Burn's Adam resuming the fused one's state");
        assert_close(&d, &e, "the fused Adam resuming Burn's state");
    }
}
