//! HDF5 paths of the released layouts (DATASET.md), shared by the readers and the synthetic writer.

use serde::{Deserialize, Serialize};

/// Every split name a loader may be asked for.
pub const SPLITS: [&str; 5] = [
    "annotrain",
    "annovalidate",
    "annotest",
    "annotest_unseen",
    "annotest_unseen_v1",
];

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
