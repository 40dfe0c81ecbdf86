//! Training and testing of EgoPAT3Dv2: the input pipeline, the training loop with a checkpoint per
//! epoch (resumed bit-identically) and the tester that writes the authors' result folders.

pub mod distributed;
pub mod error;
pub mod input;
pub mod tester;
pub mod trainer;

pub use error::{Result, TrainError};
pub use tester::{TestOptions, TestRun, test, test_positions};
pub use trainer::{TrainOptions, TrainRun, train};

#[cfg(all(test, feature = "wgpu"))]
mod gpu_tests;
#[cfg(test)]
mod pointcloud_tests;
#[cfg(test)]
mod resume_tests;
#[cfg(test)]
mod test_support;
