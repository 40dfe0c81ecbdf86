//! HDF5 paths of the released layouts (DATASET.md), shared by the readers and the synthetic writer.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::types::DatasetSource;

/// The training split (its clips are capped at [`TRAIN_MAX_FRAMES`]).
/// The datasets' colour frame rate (frames per second): the recordings' camera and the synthetic one.
pub const CAMERA_FPS: f64 = 30.0;

pub const TRAIN_SPLIT: &str = "annotrain";
/// The validation split.
pub const VALIDATE_SPLIT: &str = "annovalidate";
/// The test split of seen scenes.
pub const TEST_SPLIT: &str = "annotest";
/// The test split of unseen scenes.
pub const UNSEEN_SPLIT: &str = "annotest_unseen";
/// v2 only: the test split of the unseen scenes of EgoPAT3D v1.
pub const UNSEEN_V1_SPLIT: &str = "annotest_unseen_v1";

/// Every split name a loader may be asked for.
pub const SPLITS: [&str; 5] = [
    TRAIN_SPLIT,
    VALIDATE_SPLIT,
    TEST_SPLIT,
    UNSEEN_SPLIT,
    UNSEEN_V1_SPLIT,
];

/// File name of the v1 data file, as released.
pub const V1_DATA_FILE: &str = "dataset.hdf5";
/// File name of the v2 RGB file, as released.
pub const V2_RGB_FILE: &str = "RGB_dataset.hdf5";
/// File name of the v2 annotation/transformation file, as released.
pub const V2_ANNOTATION_FILE: &str = "annotation_transformation.hdf5";
/// File name of a synthetic set's ground-truth landmark sidecar, beside its dataset files.
pub const LANDMARKS_SIDECAR_FILE: &str = "landmarks.hdf5";

/// Which released layout a dataset uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// One HDF5 file (EgoPAT3D, `dataset.hdf5`).
    V1,
    /// An RGB file plus an annotation/transformation file (EgoPAT3Dv2).
    V2,
}

impl Layout {
    /// The dataset files of this layout in `dir`, under their released names.
    pub fn source_in(self, dir: &Path) -> DatasetSource {
        match self {
            Layout::V1 => DatasetSource::V1 {
                data: dir.join(V1_DATA_FILE),
            },
            Layout::V2 => DatasetSource::V2 {
                rgb: dir.join(V2_RGB_FILE),
                annotations: dir.join(V2_ANNOTATION_FILE),
            },
        }
    }

    /// Annotation lines of one recording: float64 (N, 9), in the v1 file or the v2 annotation file.
    pub fn annotation_path(split: &str, scene: &str, recording: &str) -> String {
        format!("{split}/{scene}/{recording}")
    }

    /// Group holding a recording's colour frames (v1: data file, v2: RGB file).
    pub fn color_group(self, scene: &str, recording: &str) -> String {
        match self {
            Layout::V1 => format!("sequences/{scene}/{recording}/color"),
            Layout::V2 => format!("color/{scene}/{recording}"),
        }
    }

    /// Encoded image bytes (uint8, 1-D) of colour frame `frame` (1-based).
    pub fn color_path(self, scene: &str, recording: &str, frame: usize) -> String {
        format!("{}/{frame}", self.color_group(scene, recording))
    }

    /// Group holding a recording's odometry (v1: data file, v2: annotation file).
    pub fn odometry_group(self, scene: &str, recording: &str) -> String {
        match self {
            Layout::V1 => format!("sequences/{scene}/{recording}/transformation/odometry"),
            Layout::V2 => format!("transformation/{scene}/{recording}"),
        }
    }

    /// float64 4x4 transform from the camera frame of frame k+1 to that of frame k.
    pub fn odometry_path(self, scene: &str, recording: &str, k: usize) -> String {
        match self {
            Layout::V1 => format!("{}/odometry{k}", self.odometry_group(scene, recording)),
            Layout::V2 => format!("{}/{k}", self.odometry_group(scene, recording)),
        }
    }

    /// v1 only: point positions (P, 3) of colour frame `frame`.
    pub fn pointxyz_path(scene: &str, recording: &str, frame: usize) -> String {
        format!("sequences/{scene}/{recording}/pointcloud/pointxyz{frame}")
    }

    /// v1 only: point colours (P, 3) of colour frame `frame`.
    pub fn pointcolor_path(scene: &str, recording: &str, frame: usize) -> String {
        format!("sequences/{scene}/{recording}/pointcloud/pointcolor{frame}")
    }

    /// v1 only: IMU rows (M, 7) `[frame, ax, ay, az, gx, gy, gz]`.
    pub fn imu_path(scene: &str, recording: &str) -> String {
        format!("sequences/{scene}/{recording}/imu")
    }

    /// A clip is used when its target z is above this (v1 reader: 0.1, v2 reader: 0).
    pub fn target_z_threshold(self) -> f64 {
        match self {
            Layout::V1 => 0.1,
            Layout::V2 => 0.0,
        }
    }
}

/// Training clips longer than this many frames are dropped (annotrain only).
pub const TRAIN_MAX_FRAMES: usize = 25;
