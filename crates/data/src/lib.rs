//! EgoPAT3D / EgoPAT3Dv2 datasets as released: HDF5 layouts, clips, per-frame ground truth,
//! frame and landmark caches, and a synthetic benchmark written in the same layouts.

pub mod atomic;
pub mod cache;
pub mod clips;
pub mod dataset;
pub mod errors;
pub mod frames;
pub mod ground_truth;
mod h5;
pub mod inspect;
pub mod intrinsics;
pub mod layout;
pub mod progress;
pub mod sensors;
pub mod synth;
pub mod types;

pub use cache::{Cache, LandmarkSource, RecordingLandmarks, SidecarFill};
pub use clips::{ClipIndex, SkipReason, SkippedClip};
pub use dataset::Dataset;
pub use errors::{DataError, Result};
pub use frames::DEFAULT_FRAME_SIZE;
pub use inspect::{ClipRecord, SplitSummary};
pub use intrinsics::Intrinsics;
pub use layout::{
    Layout, SPLITS, TEST_SPLIT, TRAIN_SPLIT, UNSEEN_SPLIT, UNSEEN_V1_SPLIT, VALIDATE_SPLIT,
};
pub use sensors::PointCloud;
pub use synth::{SynthConfig, SynthError, SynthOutput, SynthPreset};
pub use types::{Clip, ClipPart, DatasetSource, HandLandmarks};
