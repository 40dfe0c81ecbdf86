//! Errors of the online predictor and its frame sources; each names the stream, file or frame.

use std::path::PathBuf;

use crate::stream::StreamId;

/// Why a frame, a stream or a source failed.
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    /// The config, checkpoint or device could not be turned into a predictor.
    #[error(transparent)]
    Runtime(#[from] egopat3d_runtime::RuntimeError),
    /// The network rejected an input.
    #[error(transparent)]
    Model(#[from] egopat3d_model::error::ModelError),
    /// Reading the dataset or a cache failed.
    #[error(transparent)]
    Data(#[from] egopat3d_data::DataError),
    /// MediaPipe Hands failed on a frame of a stream.
    #[error("stream {stream}: hand landmarks: {source}")]
    Hands {
        /// The stream.
        stream: StreamId,
        /// What Hands said.
        #[source]
        source: egopat3d_hands::HandsError,
    },
    /// A frame came without landmarks and no MediaPipe models are loaded.
    #[error(
        "stream {stream}: the frame has no landmarks and no MediaPipe Hands models are loaded; \
         pass landmarks, or load the models (scripts/fetch-mediapipe-models.sh, \
         $EGOPAT3D_MEDIAPIPE_MODELS)"
    )]
    NoLandmarkSource {
        /// The stream.
        stream: StreamId,
    },
    /// The image has no pixels.
    #[error("stream {stream}: empty image ({width}x{height})")]
    EmptyImage {
        /// The stream.
        stream: StreamId,
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// A frame's sequence number is not after the stream's previous one.
    #[error("stream {stream}: frame {got} is not after frame {previous}")]
    OutOfOrder {
        /// The stream.
        stream: StreamId,
        /// The previous frame's number.
        previous: u64,
        /// The number received.
        got: u64,
    },
    /// One call of `Predictor::step` gave a stream more than one frame.
    #[error(
        "stream {stream}: more than one frame in one step; give each stream one frame per step"
    )]
    DuplicateFrame {
        /// The stream.
        stream: StreamId,
    },
    /// The stream was closed or evicted while its frame was in flight.
    #[error("stream {stream}: closed or evicted while its frame was being predicted")]
    Evicted {
        /// The stream.
        stream: StreamId,
    },
    /// The batched network step that held this stream's frame failed.
    #[error("stream {stream}: the network step failed: {source}")]
    NetworkStep {
        /// The stream.
        stream: StreamId,
        /// Why the step failed (shared by every stream of the batch).
        #[source]
        source: std::sync::Arc<OnlineError>,
    },
    /// The thread running MediaPipe Hands beside the backbone panicked.
    #[error("stream {stream}: the hand detection thread panicked")]
    HandsThread {
        /// The stream.
        stream: StreamId,
    },
    /// The network produced a non-finite value for a stream.
    #[error("stream {stream}: the network produced a non-finite prediction {value:?}")]
    NonFinite {
        /// The stream.
        stream: StreamId,
        /// The decoded (x, y, z).
        value: [f64; 3],
    },
    /// A tensor could not be read back.
    #[error("reading {what} back from the device: {message}")]
    Readback {
        /// Which tensor.
        what: &'static str,
        /// The backend's message.
        message: String,
    },
    /// A file or folder could not be read or written.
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
    /// An image file could not be decoded or encoded.
    #[error("{path}: {message}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A source has no frames or names no usable clip.
    #[error("{0}")]
    Source(String),
    /// ffmpeg is missing or failed.
    #[error("decoding video {path} with ffmpeg: {message}")]
    Ffmpeg {
        /// The video file.
        path: PathBuf,
        /// What went wrong (including how to install ffmpeg when it is missing).
        message: String,
    },
}

/// Result of this crate.
pub type Result<T, E = OnlineError> = std::result::Result<T, E>;

/// Wraps an I/O error with its path and action.
pub(crate) fn io(
    path: impl Into<PathBuf>,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> OnlineError {
    let path = path.into();
    move |source| OnlineError::Io {
        path,
        action,
        source,
    }
}
