//! torch's `nn.LSTM(D, D, num_layers = 2)` as two stacked `burn::nn::Lstm` layers.

use burn::nn::{Initializer, Lstm, LstmConfig, LstmState};
use burn::prelude::*;

use crate::mlp::Mlp;

/// Layers of the reference LSTM (one initial-state MLP pair per layer).
pub const LSTM_LAYERS: usize = 2;

/// A stack of [`LSTM_LAYERS`] LSTM layers, input `width`, hidden `width`.
#[derive(Config, Debug)]
pub struct StackedLstmConfig {
    /// D, the input and hidden width.
    pub width: usize,
}

/// The layers; `layers.k` holds torch's `*_l{k}` gate weights split per gate.
#[derive(Module, Debug)]
pub struct StackedLstm {
    /// Layer 0 reads the fused features, layer 1 reads layer 0's output.
    pub layers: Vec<Lstm>,
}

impl StackedLstmConfig {
    /// Builds the stack with torch's initialisation, uniform +-1/sqrt(D) for every weight and bias.
    pub fn init(&self, device: &Device) -> StackedLstm {
        let bound = 1.0 / (self.width as f64).sqrt();
        let config =
            LstmConfig::new(self.width, self.width, true).with_initializer(Initializer::Uniform {
                min: -bound,
                max: bound,
            });
        StackedLstm {
            layers: (0..LSTM_LAYERS).map(|_| config.init(device)).collect(),
        }
    }
}

impl StackedLstm {
    /// Runs the stack over [B, T, D] from the given per-layer states; returns the top layer's
    /// output [B, T, D] and the new per-layer states.
    pub fn forward(
        &self,
        input: Tensor<3>,
        states: Vec<LstmState<2>>,
    ) -> (Tensor<3>, Vec<LstmState<2>>) {
        let mut x = input;
        let mut next = Vec::with_capacity(self.layers.len());
        for (layer, state) in self.layers.iter().zip(states) {
            let (output, state) = layer.forward(x, Some(state));
            x = output;
            next.push(state);
        }
        (x, next)
    }
}

/// The reference's learned LSTM state at t = 1 from u_1 [B, D]: layer k gets (cell, hidden) =
/// (`cells[k](u_1)`, `hiddens[k](u_1)`), i.e. `initiala{k}` and `contin{k}`.
pub fn learned_initial_state(
    cells: [&Mlp; LSTM_LAYERS],
    hiddens: [&Mlp; LSTM_LAYERS],
    first: Tensor<2>,
) -> Vec<LstmState<2>> {
    cells
        .iter()
        .zip(hiddens)
        .map(|(c, h)| LstmState::new(c.forward(first.clone()), h.forward(first.clone())))
        .collect()
}
