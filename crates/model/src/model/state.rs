//! What streaming carries between frames in Burn tensors, and how the states of several streams
//! are batched into one step and split again.

use burn::nn::LstmState;
use burn::prelude::*;

use crate::error::ModelError;
use crate::temporal::TemporalState;

/// What streaming carries between frames.
#[derive(Debug, Clone)]
pub struct StreamState {
    /// Index (0-based) of the next frame.
    pub frame: usize,
    /// The temporal model's memory.
    pub temporal: TemporalState,
}

impl StreamState {
    /// The batch state of several streams, rows in their order. The states must be of one kind
    /// (LSTM or Transformer) and, for a Transformer, hold the same number of frames.
    pub fn join(states: Vec<StreamState>) -> Result<StreamState, ModelError> {
        let bad = |reason: String| ModelError::State { reason };
        let Some(frame) = states.first().map(|s| s.frame) else {
            return Err(bad("no states to batch".into()));
        };
        let temporal = match &states[0].temporal {
            TemporalState::Lstm(first) => {
                let layers = first.len();
                let mut per_stream = Vec::with_capacity(states.len());
                for (i, s) in states.into_iter().enumerate() {
                    match s.temporal {
                        TemporalState::Lstm(l) if l.len() == layers => per_stream.push(l),
                        TemporalState::Lstm(l) => {
                            return Err(bad(format!(
                                "stream {i} has {} LSTM layers, the first {layers}",
                                l.len()
                            )));
                        }
                        TemporalState::Transformer(_) => {
                            return Err(bad(format!(
                                "stream {i} holds a Transformer state, the first an LSTM state"
                            )));
                        }
                    }
                }
                let cat = |part: fn(&LstmState<2>) -> &Tensor<2>, k: usize| {
                    Tensor::cat(per_stream.iter().map(|s| part(&s[k]).clone()).collect(), 0)
                };
                TemporalState::Lstm(
                    (0..layers)
                        .map(|k| LstmState::new(cat(|s| &s.cell, k), cat(|s| &s.hidden, k)))
                        .collect(),
                )
            }
            TemporalState::Transformer(first) => {
                let frames = first.len();
                let mut per_stream = Vec::with_capacity(states.len());
                for (i, s) in states.into_iter().enumerate() {
                    match s.temporal {
                        TemporalState::Transformer(h) if h.len() == frames => per_stream.push(h),
                        TemporalState::Transformer(h) => {
                            return Err(bad(format!(
                                "stream {i} holds {} frames of history, the first {frames}",
                                h.len()
                            )));
                        }
                        TemporalState::Lstm(_) => {
                            return Err(bad(format!(
                                "stream {i} holds an LSTM state, the first a Transformer state"
                            )));
                        }
                    }
                }
                TemporalState::Transformer(
                    (0..frames)
                        .map(|t| Tensor::cat(per_stream.iter().map(|s| s[t].clone()).collect(), 0))
                        .collect(),
                )
            }
        };
        Ok(StreamState { frame, temporal })
    }

    /// The per-stream states of a batch state of `b` streams (each keeps the batch's frame).
    pub fn split(self, b: usize) -> Vec<StreamState> {
        let row = |t: &Tensor<2>, i| t.clone().narrow(0, i, 1);
        (0..b)
            .map(|i| StreamState {
                frame: self.frame,
                temporal: match &self.temporal {
                    TemporalState::Lstm(layers) => TemporalState::Lstm(
                        layers
                            .iter()
                            .map(|l| LstmState::new(row(&l.cell, i), row(&l.hidden, i)))
                            .collect(),
                    ),
                    TemporalState::Transformer(history) => TemporalState::Transformer(
                        history.iter().map(|h| h.clone().narrow(0, i, 1)).collect(),
                    ),
                },
            })
            .collect()
    }
}
