//! The reference's two-layer block `nn.Sequential(Linear, BatchNorm1d, ReLU, Linear)`.

use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, Relu};
use burn::prelude::*;

/// Linear(d_input -> d_hidden), BatchNorm1d, ReLU, Linear(d_hidden -> d_output).
#[derive(Config, Debug)]
pub struct MlpConfig {
    /// Input features.
    pub d_input: usize,
    /// Hidden features (the BatchNorm width).
    pub d_hidden: usize,
    /// Output features.
    pub d_output: usize,
}

/// The block itself; torch's Sequential indices 0, 1, 3 are `fc1`, `norm`, `fc2`.
#[derive(Module, Debug)]
pub struct Mlp {
    /// Sequential index 0.
    pub fc1: Linear,
    /// Sequential index 1 (BatchNorm1d).
    pub norm: BatchNorm,
    /// Sequential index 2.
    pub activation: Relu,
    /// Sequential index 3.
    pub fc2: Linear,
}

impl MlpConfig {
    /// Builds the block with torch's default initialisation (uniform +-1/sqrt(fan_in)).
    pub fn init(&self, device: &Device) -> Mlp {
        Mlp {
            fc1: LinearConfig::new(self.d_input, self.d_hidden).init(device),
            norm: BatchNormConfig::new(self.d_hidden).init(device),
            activation: Relu::new(),
            fc2: LinearConfig::new(self.d_hidden, self.d_output).init(device),
        }
    }
}

impl Mlp {
    /// One frame: [B, d_input] -> [B, d_output]; BatchNorm statistics over the batch.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.forward_frames(x.unsqueeze_dim(1)).squeeze_dim(1)
    }

    /// Whether BatchNorm uses batch statistics (autodiff device and not frozen), as in `BatchNorm`.
    pub fn uses_batch_statistics(&self, device: &Device) -> bool {
        device.is_autodiff() && self.norm.training.is_enabled()
    }

    /// A clip: [B, T, d_input] -> [B, T, d_output], the same as [`Mlp::forward`] frame by frame.
    ///
    /// The Linears see all B x T rows at once (one pass over each weight, one weight gradient). In
    /// training mode BatchNorm still takes its statistics per frame, as the reference (which
    /// calls every block once per frame) does; in inference mode it uses the running ones.
    pub fn forward_frames(&self, x: Tensor<3>) -> Tensor<3> {
        let [batch, frames, features] = x.dims();
        let rows = |x: Tensor<2>| {
            let [_, width] = x.dims();
            x.reshape([batch, frames, width])
        };
        let x = rows(self.fc1.forward(x.reshape([batch * frames, features])));
        let x = if self.uses_batch_statistics(&x.device()) {
            self.norm_per_frame(x)
        } else {
            let [_, _, hidden] = x.dims();
            rows(self.norm.forward(x.reshape([batch * frames, hidden])))
        };
        let [_, _, hidden] = x.dims();
        let x = self.activation.forward(x.reshape([batch * frames, hidden]));
        rows(self.fc2.forward(x))
    }

    /// Training-mode BatchNorm over [B, T, C] with each frame its own batch: one
    /// `batch_norm_train` over B samples of T x C channels (gamma and beta repeated per frame),
    /// then the running statistics moved frame after frame as T calls of torch's `BatchNorm1d`
    /// move them: the running variance takes the unbiased batch variance (x B / (B - 1); Burn's
    /// `BatchNorm` takes the biased one), the normalization the biased one, as torch does. A
    /// batch of one (which torch refuses in training) moves it by its biased variance, 0.
    fn norm_per_frame(&self, x: Tensor<3>) -> Tensor<3> {
        let [batch, frames, hidden] = x.dims();
        let norm = &self.norm;
        let per_frame = |p: Tensor<1>| {
            p.reshape([1, hidden])
                .repeat_dim(0, frames)
                .reshape([frames * hidden])
        };
        let result = burn::tensor::module::batch_norm_train(
            x.reshape([batch, frames * hidden]),
            per_frame(norm.gamma.val()),
            per_frame(norm.beta.val()),
            norm.epsilon,
        );
        let device = result.output.device();
        let momentum = norm.momentum;
        let run = |state: Tensor<1>, batch_values: Tensor<1>| {
            let batch_values = batch_values.detach().reshape([frames, hidden]);
            (0..frames).fold(state.to_device(&device), |state, t| {
                let frame = batch_values.clone().narrow(0, t, 1).reshape([hidden]);
                state
                    .mul_scalar(1.0 - momentum)
                    .add(frame.mul_scalar(momentum))
            })
        };
        let mean = run(norm.running_mean.value_sync(), result.mean);
        let unbiased = if batch > 1 {
            batch as f64 / (batch - 1) as f64
        } else {
            1.0
        };
        let var = run(
            norm.running_var.value_sync(),
            result.variance.mul_scalar(unbiased),
        );
        norm.running_mean.update(mean.detach());
        norm.running_var.update(var.detach());
        result.output.reshape([batch, frames, hidden])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    fn assert_close(name: &str, ours: Vec<f32>, theirs: Vec<f32>, tolerance: f32) {
        assert_eq!(ours.len(), theirs.len(), "{name}: lengths");
        let scale = theirs.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
        for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
            assert!(
                (a - b).abs() <= tolerance * scale,
                "{name}[{i}]: {a} vs {b} (scale {scale})"
            );
        }
    }

    /// Training mode: the batched Linears with per-frame statistics give what calling the
    /// block (Burn's BatchNorm module) once per frame gives: outputs, every gradient, and
    /// running statistics after two clips.
    #[test]
    fn frames_at_once_match_one_call_per_frame_in_training() {
        let device = Device::flex().autodiff();
        let ours = MlpConfig::new(6, 10, 7).init(&device);
        // Same weights, its own running statistics (a clone would share them).
        let per_frame = MlpConfig::new(6, 10, 7)
            .init(&device)
            .load_record(ours.clone().into_record());
        let clip = |seed: f64| {
            Tensor::<3>::random([5, 3, 6], Distribution::Normal(seed, 1.5), &device).require_grad()
        };
        for (round, seed) in [0.3, -0.7].into_iter().enumerate() {
            let x = clip(seed);
            let theirs_x = x.clone().detach().require_grad();
            let y = ours.forward_frames(x.clone());
            let state = |m: &Mlp| values(m.norm.running_mean.value_sync());
            assert_ne!(state(&ours), state(&per_frame), "the states are shared");
            let frames = (0..3)
                .map(|t| per_frame.forward(theirs_x.clone().narrow(1, t, 1).squeeze_dim(1)))
                .collect();
            let theirs_y = Tensor::stack(frames, 1);
            assert_close("output", values(y.clone()), values(theirs_y.clone()), 1e-5);
            // A loss that weighs every output differently.
            let weights = Tensor::<3>::random([5, 3, 7], Distribution::Normal(0.0, 1.0), &device);
            let g = (y * weights.clone()).sum().backward();
            let h = (theirs_y * weights).sum().backward();
            assert_close(
                "x",
                values(x.grad(&g).unwrap()),
                values(theirs_x.grad(&h).unwrap()),
                1e-4,
            );
            // fc1's bias has no gradient to speak of: BatchNorm subtracts it again.
            let parameters = |m: &Mlp, g| {
                let grad1 = |t: Tensor<1>| values(t.grad(g).unwrap());
                let grad2 = |t: Tensor<2>| values(t.grad(g).unwrap());
                [
                    ("fc1.weight", grad2(m.fc1.weight.val())),
                    ("fc2.weight", grad2(m.fc2.weight.val())),
                    ("fc2.bias", grad1(m.fc2.bias.as_ref().unwrap().val())),
                    ("gamma", grad1(m.norm.gamma.val())),
                    ("beta", grad1(m.norm.beta.val())),
                ]
            };
            for ((name, a), (_, b)) in parameters(&ours, &g)
                .into_iter()
                .zip(parameters(&per_frame, &h))
            {
                assert_close(name, a, b, 1e-4);
            }
            for (name, a, b) in [
                (
                    "running_mean",
                    &ours.norm.running_mean,
                    &per_frame.norm.running_mean,
                ),
                (
                    "running_var",
                    &ours.norm.running_var,
                    &per_frame.norm.running_var,
                ),
            ] {
                let (a, b) = (values(a.value_sync()), values(b.value_sync()));
                assert_close(&format!("{name} after clip {round}"), a, b, 1e-6);
            }
        }
        // The statistics moved away from their initial values, so the comparison above bites.
        assert!(
            values(ours.norm.running_mean.value_sync())
                .iter()
                .any(|v| v.abs() > 1e-2)
        );
    }

    /// Training mode moves the running statistics as torch's `BatchNorm1d` does (momentum 0.1,
    /// the unbiased variance of the batch), computed here from the formula in f64.
    #[test]
    fn running_statistics_follow_torch_batch_norm() {
        let device = Device::flex().autodiff();
        let mlp = MlpConfig::new(3, 4, 2).init(&device);
        let (b, t) = (5, 2);
        let x = Tensor::<3>::random([b, t, 3], Distribution::Normal(0.5, 2.0), &device);
        let hidden = values(mlp.fc1.forward(x.clone().reshape([b * t, 3])));
        mlp.forward_frames(x);
        let (mut mean, mut var) = (vec![0.0f64; 4], vec![1.0f64; 4]);
        for frame in 0..t {
            for c in 0..4 {
                let h: Vec<f64> = (0..b)
                    .map(|i| f64::from(hidden[(i * t + frame) * 4 + c]))
                    .collect();
                let mu = h.iter().sum::<f64>() / b as f64;
                let unbiased = h.iter().map(|v| (v - mu).powi(2)).sum::<f64>() / (b - 1) as f64;
                mean[c] = 0.9 * mean[c] + 0.1 * mu;
                var[c] = 0.9 * var[c] + 0.1 * unbiased;
            }
        }
        for (name, state, expected) in [
            ("running_mean", &mlp.norm.running_mean, mean),
            ("running_var", &mlp.norm.running_var, var),
        ] {
            let expected = expected.into_iter().map(|v| v as f32).collect();
            assert_close(name, values(state.value_sync()), expected, 1e-5);
        }
    }
}
