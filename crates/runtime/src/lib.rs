//! What training, testing and the live predictor share: the experiment config (presets,
//! `extends`, `--set`, validation) and the model it resolves to, the checkpoint format, the
//! inference engine, input pixel preparation and the device choice.

pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod error;
pub mod inference;
pub mod memory;
pub mod metrics;
pub mod model_config;
pub mod optimizer;
pub mod pixels;
pub mod seed;
pub mod world;

pub use error::{Result, RuntimeError};
pub use inference::{InferenceNet, InferenceState};
