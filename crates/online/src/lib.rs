//! Online EgoPAT3Dv2: frames in, a 3D action target out at every frame, for many independent
//! streams at once (their waiting frames batched into one network step), with MediaPipe Hands in
//! tracking mode when no landmarks are given, streaming post-processing, frame sources (image
//! folders, videos through the ffmpeg CLI, dataset clips) and drawing.

pub mod confidence;
pub mod draw;
pub mod error;
pub mod frame;
pub mod prediction;
pub mod predictor;
pub mod profile;
pub mod source;
pub mod stream;

pub use egopat3d_runtime::InferenceNet;
pub use error::{OnlineError, Result};
pub use frame::{Frame, LandmarkInput};
pub use prediction::Prediction;
pub use predictor::{HandsSetup, Predictor, PredictorOptions};
pub use profile::Profile;
pub use source::{FrameSource, SourceFrame};
pub use stream::StreamId;
