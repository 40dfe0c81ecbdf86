//! Errors of the hand stage.

use std::path::PathBuf;

/// What can go wrong finding, loading or running the MediaPipe models, or reading an image.
#[derive(Debug, thiserror::Error)]
pub enum HandsError {
    /// A model file is not in the models directory.
    #[error(
        "MediaPipe model {file} not found in {dir}; fetch the models with `scripts/fetch-mediapipe-models.sh {dir}` \
         (or point --models DIR or EGOPAT3D_MEDIAPIPE_MODELS at a directory holding them)"
    )]
    ModelMissing { dir: PathBuf, file: String },
    /// A file could not be read.
    #[error("cannot read {path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// The file is not a float TFLite model egopat3d can run.
    #[error("{path} is not a usable TFLite model: {reason}")]
    BadModel { path: PathBuf, reason: String },
    /// The model loads but is not the kind expected (e.g. a palm model where a landmark model belongs).
    #[error("{path} is not a {expected} model: {reason}")]
    WrongModel {
        path: PathBuf,
        expected: &'static str,
        reason: String,
    },
    /// The native engine does not implement an operator of the model.
    #[error(
        "{path}: operator {index} ({op}) is not supported by the native engine (EGOPAT3D_HANDS_ENGINE=tract may run it)"
    )]
    UnsupportedOp {
        path: PathBuf,
        index: usize,
        op: String,
    },
    /// An engine option (environment variable) has a value it cannot take.
    #[error("{var}={value:?}: expected {expected}")]
    BadEngineOption {
        var: &'static str,
        value: String,
        expected: &'static str,
    },
    /// The native engine's worker threads could not be started.
    #[error("cannot start {threads} threads for the MediaPipe models: {reason}")]
    Threads { threads: usize, reason: String },
    /// Running the model failed (wrong input size, or a tract error).
    #[error("running {path} failed: {reason}")]
    Inference { path: PathBuf, reason: String },
    /// The model produced NaN or infinity (corrupt weights).
    #[error("{path} produced non-finite values in output {output} (corrupt model file?)")]
    NonFinite { path: PathBuf, output: usize },
    /// The image has no pixels.
    #[error("image is empty ({width}x{height})")]
    EmptyImage { width: u32, height: u32 },
    /// The image file could not be decoded.
    #[error("cannot decode image {path}: {reason}")]
    Image { path: PathBuf, reason: String },
}
