//! MediaPipe Hands (the legacy CPU graph of mediapipe 0.10.21) in Rust, on MediaPipe's own .tflite models:
//! palm detection, hand ROIs, the 21-landmark model and tracking, with mp.solutions.hands' options.

pub mod anchors;
pub mod detected_hand;
pub mod detection;
pub mod draw;
pub mod engine;
pub mod error;
mod exec;
pub mod image_input;
pub mod landmark;
pub mod models;
pub mod palm;
pub mod pass;
pub mod rect;
mod tflite;
pub mod tracking;
pub mod warp;

pub use detected_hand::{Hand, Handedness, HandsJson};
pub use engine::{Engine, EngineOptions, Network, Workers};
pub use error::HandsError;
pub use image_input::{load_rgb, to_rgb};
pub use models::{Complexity, ModelFiles, model_files, models_dir};
pub use tracking::{Hands, HandsOptions};
