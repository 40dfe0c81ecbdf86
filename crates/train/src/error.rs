//! Errors of training, testing and tables: each names the file, key or clip it is about.

use std::path::PathBuf;

use crate::config::ConfigError;

/// Why a training, test or table run stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The experiment config is bad.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Reading the dataset or a cache failed.
    #[error(transparent)]
    Data(#[from] egopat3d_data::DataError),
    /// The model rejected a config or an input.
    #[error(transparent)]
    Model(#[from] egopat3d_model::error::ModelError),
    /// A file could not be read or written.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint is missing, incomplete or does not match the config.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint folder or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A recording has no landmark cache entry for the configured landmark source.
    #[error(
        "no hand landmarks cached for {scene}/{recording} (landmark source `{params}`); fill the \
         landmark cache first, or set hand.source = \"none\""
    )]
    MissingLandmarks {
        /// Scene.
        scene: String,
        /// Recording.
        recording: String,
        /// Landmark source parameters the entry is keyed by.
        params: String,
    },
    /// A frame read from the cache has the wrong size.
    #[error(
        "frame {frame} of {scene}/{recording}: got {got} bytes, expected {expected} ({size}x{size} RGB)"
    )]
    FrameSize {
        /// Scene.
        scene: String,
        /// Recording.
        recording: String,
        /// Frame number.
        frame: usize,
        /// Bytes received.
        got: usize,
        /// Bytes expected.
        expected: usize,
        /// Configured input size.
        size: usize,
    },
    /// Ground truth and frames of a clip disagree in length.
    #[error("clip {scene}/{recording} row {row}: {got} ground-truth points for {expected} frames")]
    GroundTruthLength {
        /// Scene.
        scene: String,
        /// Recording.
        recording: String,
        /// Annotation row.
        row: usize,
        /// Points received.
        got: usize,
        /// Frames of the clip.
        expected: usize,
    },
    /// A split has no usable clips.
    #[error("split `{split}` has no usable clips ({skipped} skipped)")]
    EmptySplit {
        /// The split.
        split: String,
        /// How many clips its loader skipped.
        skipped: usize,
    },
    /// The loss became NaN or infinite.
    #[error("epoch {epoch} step {step}: the loss is {value} (diverged); lower train.lr")]
    Diverged {
        /// Epoch (1-based).
        epoch: usize,
        /// Step in the epoch.
        step: usize,
        /// The loss value.
        value: f64,
    },
    /// The synthetic benchmark could not be generated or read.
    #[error("synthetic benchmark: {0}")]
    Synth(String),
    /// Evaluation of a result folder failed.
    #[error("evaluation: {0}")]
    Eval(String),
}

/// Result of this crate.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

/// Wraps an I/O error with its path and action.
pub(crate) fn io(
    path: impl Into<PathBuf>,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |source| TrainError::Io {
        path,
        action,
        source,
    }
}
