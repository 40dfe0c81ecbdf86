//! Per-epoch metrics, written as JSON lines (`metrics.jsonl`, one object per finished epoch).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Result, io};

/// File name of a run's metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";

/// What one epoch did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochMetrics {
    /// Epoch, 1-based.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches.
    pub train_loss: f64,
    /// Mean validation loss (the full training loss, eval mode) over the validation batches.
    pub val_loss: f64,
    /// Mean validation position (TWR) term, the reference's validation loss.
    pub val_position: f64,
    /// Learning rate of the epoch.
    pub lr: f64,
    /// Training clips seen.
    pub clips: usize,
    /// Wall-clock seconds of the epoch (training + validation).
    pub seconds: f64,
}

/// Rewrites the metrics log of `run` from the full history (atomically).
pub fn write_log(run: &Path, history: &[EpochMetrics]) -> Result<()> {
    let mut text = String::new();
    for m in history {
        // Plain numbers and strings always serialize.
        text.push_str(&serde_json::to_string(m).unwrap_or_default());
        text.push('\n');
    }
    let path = run.join(METRICS_FILE);
    egopat3d_data::atomic::write(&path, text.as_bytes())
        .map_err(io(path, "writing the metrics log"))
}
