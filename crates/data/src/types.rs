//! Plain data types shared by every stage: where a dataset lives, a clip, a frame's hand landmarks.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::layout::{LANDMARKS_SIDECAR_FILE, Layout};

/// Where a dataset lives: `--data FILE` (v1) or `--rgb FILE --annotations FILE` (v2); configs say the same.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DatasetSource {
    /// EgoPAT3D: one HDF5 file.
    V1 { data: PathBuf },
    /// EgoPAT3Dv2: RGB file and annotation/transformation file.
    V2 { rgb: PathBuf, annotations: PathBuf },
}

impl DatasetSource {
    /// The source named by optional `data` (v1) or `rgb` + `annotations` (v2) paths, as the
    /// command line and configs give them; `data` wins; None when neither is complete.
    pub fn from_paths(
        data: Option<&PathBuf>,
        rgb: Option<&PathBuf>,
        annotations: Option<&PathBuf>,
    ) -> Option<DatasetSource> {
        match (data, rgb, annotations) {
            (Some(data), _, _) => Some(DatasetSource::V1 { data: data.clone() }),
            (None, Some(rgb), Some(annotations)) => Some(DatasetSource::V2 {
                rgb: rgb.clone(),
                annotations: annotations.clone(),
            }),
            _ => None,
        }
    }

    /// The layout this source uses.
    pub fn layout(&self) -> Layout {
        match self {
            DatasetSource::V1 { .. } => Layout::V1,
            DatasetSource::V2 { .. } => Layout::V2,
        }
    }

    /// The file holding the colour frames (v1: the data file, v2: the RGB file).
    pub fn frames_file(&self) -> &Path {
        match self {
            DatasetSource::V1 { data } => data,
            DatasetSource::V2 { rgb, .. } => rgb,
        }
    }

    /// Where a synthetic set's ground-truth landmark sidecar lies: beside the frames file.
    pub fn landmarks_sidecar(&self) -> PathBuf {
        let dir = self.frames_file().parent().unwrap_or(Path::new(""));
        dir.join(LANDMARKS_SIDECAR_FILE)
    }
}

/// Which half of an annotation line a clip comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ClipPart {
    /// Frames s..m, target (x1, y1, z1).
    A,
    /// Frames m..e, target (x2, y2, z2).
    B,
}

/// One clip: colour frames start+1 ..= end, target in the camera frame of frame `start`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clip {
    pub split: String,
    pub scene: String,
    pub recording: String,
    /// s: the odometry index of the first step and the frame the target is expressed in.
    pub start: usize,
    /// e: the last colour frame.
    pub end: usize,
    pub target: [f64; 3],
    /// Row of the annotation array this clip came from.
    pub row: usize,
    pub part: ClipPart,
}

impl Clip {
    /// Number of frames n = end - start (0 for a malformed clip with end < start).
    pub fn len(&self) -> usize {
        self.end.saturating_sub(self.start)
    }

    /// True for a clip with no frames (never yielded by the loaders).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Colour frame numbers (1-based) of the clip's steps: start+1 ..= end.
    pub fn frames(&self) -> std::ops::RangeInclusive<usize> {
        self.start + 1..=self.end
    }
}

/// MediaPipe hand landmarks of one frame (at most one hand, as the reference uses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandLandmarks {
    /// 21 (x, y) normalized to the image, MediaPipe order.
    pub xy: [[f32; 2]; 21],
    /// 21 (x, y, z) world landmarks in metres (hand-centred); zeros when unknown.
    pub world: [[f32; 3]; 21],
    /// true = "Right" in MediaPipe's (mirrored-image) convention.
    pub right: bool,
    /// Presence / handedness score.
    pub score: f32,
}
