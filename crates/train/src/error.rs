//! Errors of training and testing: each names the file, key or clip it is about.

use egopat3d_runtime::RuntimeError;
use egopat3d_runtime::config::ConfigError;

pub(crate) use egopat3d_runtime::error::io;

/// Why a training or test run stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A config, checkpoint, file, dataset or model error (see [`RuntimeError`]).
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// A recording has no landmark cache entry for the configured landmark source.
    #[error(
        "no hand landmarks cached for {scene}/{recording} (landmark source `{params}`); fill the \
         landmark cache first (`egopat3d landmarks` runs MediaPipe; `egopat3d landmarks \
         --from-sidecar` copies a synthetic set's ground truth for hand.source = \"synthetic\"), \
         or set hand.source = \"none\""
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
    /// A network of another kind than the config's `model.network` (a checkpoint of another row).
    #[error("the network is not the {expected:?} network model.network names")]
    WrongNetwork {
        /// The config's network.
        expected: egopat3d_runtime::config::Network,
    },
    /// The point-cloud network was given a dataset without point clouds.
    #[error(
        "{file}: model.network = \"pointcloud\" needs the EgoPAT3D (v1) file (`--data`), the only \
         layout with point clouds and IMU rows"
    )]
    PointClouds {
        /// The dataset file.
        file: std::path::PathBuf,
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
    /// Another system's positions for a clip (`test_positions`) do not cover its frames.
    #[error(
        "clip {scene}/{recording} from frame {start}: {got} position values for {expected} (x y z per frame)"
    )]
    PositionCount {
        /// Scene.
        scene: String,
        /// Recording.
        recording: String,
        /// First frame of the clip.
        start: usize,
        /// Values received.
        got: usize,
        /// 3 x the clip's frames.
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
    /// The synthetic benchmark's ground truth could not be read.
    #[error(transparent)]
    Synth(#[from] egopat3d_data::SynthError),
    /// A result folder could not be written.
    #[error(transparent)]
    ResultFolder(#[from] egopat3d_eval::EvalError),
}

/// Result of this crate.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

impl From<ConfigError> for TrainError {
    fn from(e: ConfigError) -> Self {
        Self::Runtime(e.into())
    }
}

impl From<egopat3d_data::DataError> for TrainError {
    fn from(e: egopat3d_data::DataError) -> Self {
        Self::Runtime(e.into())
    }
}

impl From<egopat3d_model::error::ModelError> for TrainError {
    fn from(e: egopat3d_model::error::ModelError) -> Self {
        Self::Runtime(e.into())
    }
}
