//! A `burn::nn::Lstm` layer with its four gates fused: one [D_in, 4D] Linear for the input and
//! one [D, 4D] for the hidden state, gate blocks in torch's order i, f, g, o.

use burn::nn::Lstm;
use burn::nn::activation::Activation;
use burn::nn::{GateController, Linear as BurnLinear};
use egopat3d_kernels::{Epilogue, Linear, LinearWeights, Precision, Rows};

use super::extract;
use super::state::HostState;
use crate::error::ModelError;

/// One LSTM layer: gates = x W_x + (b_x + b_h) + h W_h.
#[derive(Debug, Clone)]
pub(crate) struct FastLstm {
    input: Linear,
    hidden: Linear,
}

/// The error for an LSTM option the fast path does not implement.
fn unsupported(reason: &str) -> ModelError {
    ModelError::Unsupported {
        what: "this LSTM layer",
        reason: reason.to_string(),
    }
}

/// Side by side: `parts` of [rows, n_i] each -> [rows, sum n_i]; their biases side by side
/// (zeros for a part without), absent when no part has one.
fn concat_outputs(parts: &[LinearWeights]) -> LinearWeights {
    let rows = parts.first().map_or(0, |p| p.inputs);
    let outputs = parts.iter().map(|p| p.outputs).sum();
    let weight = (0..rows)
        .flat_map(|r| {
            parts
                .iter()
                .flat_map(move |p| &p.weight[r * p.outputs..(r + 1) * p.outputs])
        })
        .copied()
        .collect();
    let bias = parts.iter().any(|p| p.bias.is_some()).then(|| {
        parts
            .iter()
            .flat_map(|p| p.bias.clone().unwrap_or_else(|| vec![0.0; p.outputs]))
            .collect()
    });
    LinearWeights {
        weight,
        bias,
        inputs: rows,
        outputs,
    }
}

/// `a`'s weight with the bias `a.bias + b.bias`.
fn with_summed_bias(mut a: LinearWeights, b: Option<Vec<f32>>) -> LinearWeights {
    a.bias = match (a.bias, b) {
        (Some(x), Some(y)) => Some(x.iter().zip(&y).map(|(x, y)| x + y).collect()),
        (x, y) => x.or(y),
    };
    a
}

impl FastLstm {
    /// From a forward, batch-first Burn layer with sigmoid gates and tanh cell and hidden
    /// activations, without clipping or a coupled forget gate (what `StackedLstmConfig` builds).
    pub(crate) fn new(what: &str, lstm: &Lstm, precision: Precision) -> Result<Self, ModelError> {
        let checks = [
            (lstm.batch_first, "needs batch_first"),
            (!lstm.reverse, "needs a forward (not reversed) layer"),
            (lstm.clip.is_none(), "needs no cell-state clipping"),
            (
                matches!(lstm.gate_activation, Activation::Sigmoid(_))
                    && matches!(lstm.cell_activation, Activation::Tanh(_))
                    && matches!(lstm.hidden_activation, Activation::Tanh(_)),
                "needs sigmoid gates and tanh cell / hidden activations",
            ),
        ];
        if let Some((_, reason)) = checks.iter().find(|(ok, _)| !ok) {
            return Err(unsupported(reason));
        }
        let Some(forget) = lstm.forget_gate.as_ref().filter(|_| !lstm.input_forget) else {
            return Err(unsupported(
                "needs its own forget gate (not coupled to the input gate)",
            ));
        };
        let gates = [&lstm.input_gate, forget, &lstm.cell_gate, &lstm.output_gate];
        let side = |pick: fn(&GateController) -> &BurnLinear, name: &str| {
            gates
                .iter()
                // A clone shares the buffers: reading it copies them, once (the gates are put
                // side by side anyway).
                .map(|g| extract::linear(&format!("{what}.{name}"), pick(g).clone()))
                .collect::<Result<Vec<_>, _>>()
                .map(|parts| concat_outputs(&parts))
        };
        let input = side(|g| &g.input_transform, "input_transform")?;
        let mut hidden = side(|g| &g.hidden_transform, "hidden_transform")?;
        let input = with_summed_bias(input, hidden.bias.take());
        Ok(Self {
            input: extract::pack(&format!("{what}.input"), input, precision, Rows::Few)?,
            hidden: extract::pack(&format!("{what}.hidden"), hidden, precision, Rows::Few)?,
        })
    }

    /// D, the hidden width.
    pub(crate) fn width(&self) -> usize {
        self.hidden.inputs()
    }

    /// One time step over a batch of `m`: `x` [m, D_in] and the state -> the new state (whose
    /// hidden part is the layer's output).
    pub(crate) fn step(&self, x: &[f32], state: &HostState, m: usize) -> HostState {
        let d = self.width();
        let mut gates = vec![0.0; m * 4 * d];
        self.input.forward(x, m, &mut gates, Epilogue::None);
        self.hidden
            .forward(&state.hidden, m, &mut gates, Epilogue::Accumulate);
        let mut cell = vec![0.0; m * d];
        let mut hidden = vec![0.0; m * d];
        for b in 0..m {
            let g = &gates[b * 4 * d..(b + 1) * 4 * d];
            for j in 0..d {
                let (i, f) = (sigmoid(g[j]), sigmoid(g[d + j]));
                let (c, o) = (g[2 * d + j].tanh(), sigmoid(g[3 * d + j]));
                let k = b * d + j;
                cell[k] = f * state.cell[k] + i * c;
                hidden[k] = o * cell[k].tanh();
            }
        }
        HostState { cell, hidden }
    }
}

/// The logistic function.
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}
