//! Errors of the evaluation crate: every one names the file (and line) it is about.

use std::path::PathBuf;

/// What can go wrong reading, scoring or writing results.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file or folder could not be read, written or listed.
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// A results folder that holds no `{scene}/{recording}/{start}-{end}.txt` files.
    #[error(
        "{path}: no clip results found (expected {{scene}}/{{recording}}/{{start}}-{{end}}.txt with {{start}}-{{end}}_gt.txt beside it)"
    )]
    NoResults { path: PathBuf },
    /// A prediction file without its `_gt.txt` partner.
    #[error("{pred}: no ground truth file {gt} beside it")]
    MissingGroundTruth { pred: PathBuf, gt: PathBuf },
    /// A line that is not what the format expects.
    #[error("{path}:{line}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A file with no rows.
    #[error("{path}: no rows (expected one x,y,z row per frame)")]
    Empty { path: PathBuf },
    /// Predictions and ground truth of one clip with different frame counts.
    #[error("{pred}: {pred_rows} prediction rows but {gt_rows} ground-truth rows in {gt}")]
    LengthMismatch {
        pred: PathBuf,
        gt: PathBuf,
        pred_rows: usize,
        gt_rows: usize,
    },
    /// A stage that no clip of a results folder has frames in, so its mean is undefined.
    #[error(
        "{path}: no clip has frames in stage {stage} ({lo}%..{hi}%); clips need at least 2 frames",
        lo = stage * 10,
        hi = stage * 10 + 10
    )]
    EmptyStage { path: PathBuf, stage: usize },
    /// Bad values handed to a writer (length mismatch, non-finite, bad names).
    #[error("cannot write clip {what}: {message}")]
    BadClip { what: String, message: String },
    /// The Random baseline found no ground-truth labels to take its box from.
    #[error("split {split}: no ground-truth labels to take the Random baseline's box from")]
    NoLabels { split: String },
    /// A results folder that already holds clip files, written into without `overwrite`.
    #[error(
        "{path}: already holds clip results (e.g. {example}); pick another folder or allow overwriting"
    )]
    NotEmpty { path: PathBuf, example: PathBuf },
    /// The dataset reader failed.
    #[error(transparent)]
    Dataset(#[from] egopat3d_data::DataError),
    /// The chart could not be drawn or encoded.
    #[error("{path}: chart: {message}")]
    Chart { path: PathBuf, message: String },
    /// A report could not be serialized.
    #[error("{path}: {error}")]
    Json {
        path: PathBuf,
        error: serde_json::Error,
    },
}

/// Result with [`EvalError`].
pub type Result<T> = std::result::Result<T, EvalError>;

/// Wraps an I/O error with the path it concerns.
pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> EvalError {
    let path = path.into();
    move |error| EvalError::Io { path, error }
}
