//! Experiment configs and presets, training, checkpoints and testing of EgoPAT3Dv2.

pub mod config;
pub mod error;
pub mod inference;
pub mod input;
pub mod model_config;

pub use error::{Result, TrainError};
pub mod checkpoint;
pub mod metrics;
pub mod synthetic;
pub mod trainer;

pub use trainer::{TrainOptions, TrainRun, train};
pub mod tester;

pub use tester::{TestOptions, TestRun, test};

pub mod demo;
#[cfg(test)]
mod resume_tests;
pub mod table;
