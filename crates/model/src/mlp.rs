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
        let x = self.fc1.forward(x);
        let x = self.norm.forward(x);
        let x = self.activation.forward(x);
        self.fc2.forward(x)
    }

    /// Whether BatchNorm uses batch statistics (autodiff device and not frozen), as in `BatchNorm`.
    pub fn uses_batch_statistics(&self, device: &Device) -> bool {
        device.is_autodiff() && self.norm.training.is_enabled()
    }

    /// A clip: [B, T, d_input] -> [B, T, d_output], the same as [`Mlp::forward`] frame by frame.
    ///
    /// In training mode each frame is its own BatchNorm batch, as in the reference (which calls
    /// every block once per frame); in inference mode the frames are folded into one call.
    pub fn forward_frames(&self, x: Tensor<3>) -> Tensor<3> {
        let [batch, frames, features] = x.dims();
        if self.uses_batch_statistics(&x.device()) {
            let outputs = x
                .iter_dim(1)
                .map(|frame| self.forward(frame.squeeze_dim(1)))
                .collect();
            Tensor::stack(outputs, 1)
        } else {
            let y = self.forward(x.reshape([batch * frames, features]));
            let [_, out] = y.dims();
            y.reshape([batch, frames, out])
        }
    }
}
