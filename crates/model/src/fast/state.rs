//! The fast path's streaming state, kept on the host between frames (no round trip through Burn
//! tensors), and how the states of several streams are batched into one step and split again.

use crate::error::ModelError;

/// (cell, hidden) of one LSTM layer, [B, D] each, row-major on the host.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct HostState {
    /// Cell state c.
    pub(crate) cell: Vec<f32>,
    /// Hidden state h.
    pub(crate) hidden: Vec<f32>,
}

/// What [`super::FastNet`] carries between frames of B streams.
#[derive(Debug, Clone, PartialEq)]
pub struct FastState {
    /// Index (0-based) of the next frame.
    pub frame: usize,
    /// Streams in the batch.
    pub(crate) batch: usize,
    /// Every LSTM layer's (cell, hidden).
    pub(crate) layers: Vec<HostState>,
}

impl FastState {
    /// Streams in the batch.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The batch state of several streams, rows in their order; they must have as many LSTM
    /// layers of the same width.
    pub fn join(states: Vec<FastState>) -> Result<FastState, ModelError> {
        let bad = |reason: String| ModelError::State { reason };
        let Some(first) = states.first() else {
            return Err(bad("no states to batch".into()));
        };
        let (frame, layers) = (first.frame, first.layers.len());
        let width = first.width();
        let mut joined = vec![
            HostState {
                cell: Vec::new(),
                hidden: Vec::new(),
            };
            layers
        ];
        let mut batch = 0;
        for (i, s) in states.iter().enumerate() {
            if s.layers.len() != layers || s.width() != width {
                return Err(bad(format!(
                    "stream {i} has {} LSTM layers of width {}, the first {layers} of width {width}",
                    s.layers.len(),
                    s.width()
                )));
            }
            for (out, layer) in joined.iter_mut().zip(&s.layers) {
                out.cell.extend_from_slice(&layer.cell);
                out.hidden.extend_from_slice(&layer.hidden);
            }
            batch += s.batch;
        }
        Ok(FastState {
            frame,
            batch,
            layers: joined,
        })
    }

    /// The per-stream states of a batch state (each keeps the batch's frame).
    pub fn split(self) -> Vec<FastState> {
        let d = self.width();
        (0..self.batch)
            .map(|i| FastState {
                frame: self.frame,
                batch: 1,
                layers: self
                    .layers
                    .iter()
                    .map(|l| HostState {
                        cell: l.cell[i * d..(i + 1) * d].to_vec(),
                        hidden: l.hidden[i * d..(i + 1) * d].to_vec(),
                    })
                    .collect(),
            })
            .collect()
    }

    /// D, the LSTM width.
    fn width(&self) -> usize {
        self.layers
            .first()
            .map_or(0, |l| l.cell.len() / self.batch.max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(frame: usize, rows: &[f32]) -> FastState {
        FastState {
            frame,
            batch: rows.len(),
            layers: (0..2)
                .map(|k| HostState {
                    cell: rows.iter().flat_map(|&r| [r, r + k as f32]).collect(),
                    hidden: rows.iter().flat_map(|&r| [-r, -r - k as f32]).collect(),
                })
                .collect(),
        }
    }

    #[test]
    fn join_then_split_gives_back_each_stream() {
        let (a, b) = (state(3, &[1.0]), state(3, &[2.0, 5.0]));
        let joined = FastState::join(vec![a.clone(), b]).unwrap();
        assert_eq!(joined.batch(), 3);
        assert_eq!(joined.layers[1].cell, vec![1.0, 2.0, 2.0, 3.0, 5.0, 6.0]);
        let parts = joined.split();
        assert_eq!(parts.len(), 3);
        assert_eq!(parts[0], a);
        assert_eq!(parts[2], state(3, &[5.0]));
    }

    #[test]
    fn states_of_another_shape_are_an_error() {
        let mut other = state(1, &[1.0]);
        other.layers.pop();
        let e = FastState::join(vec![state(1, &[1.0]), other]).unwrap_err();
        assert!(e.to_string().contains("stream 1 has 1 LSTM layers"), "{e}");
        assert!(FastState::join(Vec::new()).is_err());
    }
}
