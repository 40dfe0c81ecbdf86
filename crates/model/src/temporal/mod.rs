//! The temporal model over the fused per-frame features: a 2-layer LSTM or a causal Transformer.

mod lstm;
mod transformer;

pub use lstm::{LSTM_LAYERS, StackedLstm, StackedLstmConfig, learned_initial_state};
pub use transformer::{CausalTransformer, TransformerConfig};

use burn::nn::LstmState;
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// Which temporal model (`model.temporal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Temporal {
    /// 2-layer LSTM with the learned initial state (the paper's model).
    Lstm,
    /// Causal 2-layer Transformer encoder (Table I "EgoPAT3Dv2_Transformer").
    Transformer,
}

/// The reference's `temporalnet`.
#[derive(Module, Debug)]
pub enum TemporalNet {
    /// `nn.LSTM(D, D, 2)`.
    Lstm(StackedLstm),
    /// `TransformerPureEncoder(D, 8, 2048, 2)`.
    Transformer(CausalTransformer),
}

/// What the temporal model carries from one frame to the next when streaming.
#[derive(Debug, Clone)]
pub enum TemporalState {
    /// (cell, hidden) of each LSTM layer, [B, D] each.
    Lstm(Vec<LstmState<2>>),
    /// The fused features of every frame so far, [B, 1, D] each.
    Transformer(Vec<Tensor<3>>),
}
