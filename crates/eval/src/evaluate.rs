//! Scoring a result folder: clip stage means -> recording means over its clips -> table means
//! over recordings, in centimetres, with the weighted Overall.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::protocol::{STAGES, Stages, clip_stages, frame_errors, mean_stages, overall};
use crate::result_folder::{list_clips, read_clip};
use egopat3d_data::progress::bar as progress_bar;

/// The score of one result folder: a row of the paper's table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalResult {
    /// The result folder's name (its last path component).
    pub name: String,
    /// Mean error per stage of normalized time (10% .. 100%), centimetres.
    pub stages: [f64; STAGES],
    /// Stages weighted by linspace(2, 1, 10), centimetres.
    pub overall: f64,
    /// Recordings scored.
    pub recordings: usize,
    /// Clips scored.
    pub clips: usize,
}

/// Scores a result folder written by egopat3d or the authors' test_DDP.py.
///
/// As eval.py: a recording's stage value is the mean over its clips with frames in that stage,
/// times 100; the table's is the mean over recordings. Where eval.py would print NaN (a
/// recording none of whose clips reaches a stage, e.g. only 1- or 2-frame clips), that recording
/// is left out of that stage's mean and a warning is logged; a stage no recording reaches is an
/// error.
pub fn evaluate_dir(dir: &Path) -> Result<EvalResult> {
    let clips = list_clips(dir)?;
    let bar = progress_bar(clips.len() as u64, "scoring", "clips");
    let mut recordings: Vec<Stages> = Vec::new();
    let mut current: Vec<Stages> = Vec::new();
    for (k, clip) in clips.iter().enumerate() {
        let (pred, gt) = read_clip(clip)?;
        if pred.len() != clip.end.saturating_sub(clip.start) {
            tracing::debug!(
                "{}: {} rows for a clip named {}-{}",
                clip.pred.display(),
                pred.len(),
                clip.start,
                clip.end
            );
        }
        current.push(clip_stages(&frame_errors(&pred, &gt)));
        let last_of_recording = clips
            .get(k + 1)
            .is_none_or(|next| (&next.scene, &next.recording) != (&clip.scene, &clip.recording));
        if last_of_recording {
            let rec = mean_stages(&current).map(|v| v.map(|m| m * 100.0));
            if let Some(b) = rec.iter().position(Option::is_none) {
                tracing::warn!(
                    "{}/{}: no clip reaches stage {} (eval.py would give NaN); left out of that stage",
                    clip.scene,
                    clip.recording,
                    b + 1
                );
            }
            recordings.push(rec);
            current.clear();
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let table = mean_stages(&recordings);
    let mut stages = [0.0; STAGES];
    for (b, v) in table.iter().enumerate() {
        stages[b] = v.ok_or_else(|| EvalError::EmptyStage {
            path: dir.to_path_buf(),
            stage: b,
        })?;
    }
    Ok(EvalResult {
        name: folder_name(dir),
        stages,
        overall: overall(&stages),
        recordings: recordings.len(),
        clips: clips.len(),
    })
}

/// The last component of `dir` (resolving `.` and `..` when possible).
fn folder_name(dir: &Path) -> String {
    let resolved = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    resolved
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string())
}
