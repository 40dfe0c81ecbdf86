//! An opened dataset (v1: one HDF5 file; v2: RGB file + annotation file) and its raw readers.

use std::path::Path;

use crate::errors::{DataError, Result};
use crate::h5::{H5, Shape};
use crate::layout::{Layout, SPLITS};
use crate::types::DatasetSource;

/// An opened dataset: holds the HDF5 file handles (thread-safe; `Dataset` is `Send + Sync`).
#[derive(Debug, Clone)]
pub struct Dataset {
    source: DatasetSource,
    /// The file holding colour frames (v1: the data file, v2: the RGB file).
    frames: H5,
    /// The file holding annotations and odometry (v1: the data file, v2: the annotation file).
    meta: H5,
}

impl Dataset {
    /// Opens the files of `source` and checks their top-level groups.
    pub fn open(source: &DatasetSource) -> Result<Dataset> {
        let (frames, meta) = match source {
            DatasetSource::V1 { data } => {
                let file = H5::open(data, "an EgoPAT3D v1 HDF5 file")?;
                file.group("sequences", "v1 recordings: sequences/{scene}/{recording}")?;
                (file.clone(), file)
            }
            DatasetSource::V2 { rgb, annotations } => {
                let frames = H5::open(rgb, "an EgoPAT3Dv2 RGB HDF5 file")?;
                frames.group(
                    "color",
                    "v2 colour frames: color/{scene}/{recording}/{frame}",
                )?;
                let meta = H5::open(annotations, "an EgoPAT3Dv2 annotation HDF5 file")?;
                meta.group(
                    "transformation",
                    "v2 odometry: transformation/{scene}/{recording}/{k}",
                )?;
                (frames, meta)
            }
        };
        Ok(Dataset {
            source: source.clone(),
            frames,
            meta,
        })
    }

    /// The layout of the files.
    pub fn layout(&self) -> Layout {
        self.source.layout()
    }

    /// Where the dataset lives.
    pub fn source(&self) -> &DatasetSource {
        &self.source
    }

    /// The file holding colour frames (v1: the data file, v2: the RGB file).
    pub fn frames_file(&self) -> &Path {
        self.frames.path()
    }

    /// The file holding annotations and odometry (v1: the data file, v2: the annotation file).
    pub fn annotations_file(&self) -> &Path {
        self.meta.path()
    }

    /// The names of [`SPLITS`] present in the file, in that order.
    pub fn splits(&self) -> Vec<String> {
        SPLITS
            .iter()
            .filter(|s| self.meta.has(s))
            .map(|s| s.to_string())
            .collect()
    }

    /// Scenes of a split, in HDF5 name order.
    pub fn scenes(&self, split: &str) -> Result<Vec<String>> {
        self.meta
            .member_names(split, "an annotation split: {split}/{scene}/{recording}")
    }

    /// Recordings of a scene in a split, in HDF5 name order.
    pub fn recordings(&self, split: &str, scene: &str) -> Result<Vec<String>> {
        self.meta.member_names(
            &format!("{split}/{scene}"),
            "a scene of an annotation split: {split}/{scene}/{recording}",
        )
    }

    /// Annotation lines `[s, m, e, x1, y1, z1, x2, y2, z2]` of one recording, unvalidated.
    pub fn annotations(&self, split: &str, scene: &str, recording: &str) -> Result<Vec<[f64; 9]>> {
        let path = Layout::annotation_path(split, scene, recording);
        let (data, _) = self.meta.read_floats(
            &path,
            Shape::Cols(9),
            "annotation lines [s, m, e, x1, y1, z1, x2, y2, z2]",
        )?;
        Ok(data
            .chunks_exact(9)
            .map(|r| [r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]])
            .collect())
    }

    /// HDF5 path of `odometry[k]` of a recording.
    pub fn odometry_path(&self, scene: &str, recording: &str, k: usize) -> String {
        self.layout().odometry_path(scene, recording, k)
    }

    /// `odometry[k]`: the 4x4 transform from the camera frame of frame k+1 to that of frame k.
    pub fn odometry(&self, scene: &str, recording: &str, k: usize) -> Result<[[f64; 4]; 4]> {
        let path = self.odometry_path(scene, recording, k);
        if !self.meta.has(&path) {
            let group = self.layout().odometry_group(scene, recording);
            let count = self
                .meta
                .member_count(&group, "a recording's odometry matrices")?;
            return Err(DataError::BeyondRecording {
                file: self.meta.path().to_path_buf(),
                path,
                what: "odometry index",
                index: k,
                available: format!("{count} odometry matrices in `{group}`"),
            });
        }
        let (m, _) =
            self.meta
                .read_floats(&path, Shape::Fixed(&[4, 4]), "a 4x4 rigid transform")?;
        if m.iter().any(|v| !v.is_finite()) {
            return Err(DataError::BadValue {
                file: self.meta.path().to_path_buf(),
                path,
                problem: "non-finite entry".to_string(),
                expected: "a finite 4x4 rigid transform".to_string(),
            });
        }
        Ok([
            [m[0], m[1], m[2], m[3]],
            [m[4], m[5], m[6], m[7]],
            [m[8], m[9], m[10], m[11]],
            [m[12], m[13], m[14], m[15]],
        ])
    }

    /// HDF5 path of colour frame `frame` (1-based) in the frames file.
    pub fn frame_path(&self, scene: &str, recording: &str, frame: usize) -> String {
        self.layout().color_path(scene, recording, frame)
    }

    /// Number of colour frames a recording holds.
    pub fn frame_count(&self, scene: &str, recording: &str) -> Result<usize> {
        self.frames.member_count(
            &self.layout().color_group(scene, recording),
            "a recording's colour frames",
        )
    }

    /// The colour frame numbers a recording holds, ascending (members whose name is not a
    /// decimal number are not frames and are left out).
    pub fn frame_numbers(&self, scene: &str, recording: &str) -> Result<Vec<usize>> {
        let group = self.layout().color_group(scene, recording);
        let names = self
            .frames
            .member_names(&group, "a recording's colour frames")?;
        Ok(numbered(&names, ""))
    }

    /// The odometry indices k a recording holds, ascending.
    pub fn odometry_indices(&self, scene: &str, recording: &str) -> Result<Vec<usize>> {
        let group = self.layout().odometry_group(scene, recording);
        let prefix = match self.layout() {
            Layout::V1 => "odometry",
            Layout::V2 => "",
        };
        let names = self
            .meta
            .member_names(&group, "a recording's odometry matrices")?;
        Ok(numbered(&names, prefix))
    }

    /// The encoded (JPEG/PNG) bytes of colour frame `frame` (1-based).
    pub fn frame_bytes(&self, scene: &str, recording: &str, frame: usize) -> Result<Vec<u8>> {
        let path = self.frame_path(scene, recording, frame);
        if !self.frames.has(&path) {
            let group = self.layout().color_group(scene, recording);
            let count = self.frame_count(scene, recording)?;
            return Err(DataError::BeyondRecording {
                file: self.frames.path().to_path_buf(),
                path,
                what: "colour frame",
                index: frame,
                available: format!("{count} colour frames in `{group}`"),
            });
        }
        self.frames
            .read_bytes(&path, "encoded JPEG/PNG bytes of one colour frame")
    }

    /// v1 only: the IMU rows `[frame, ax, ay, az, gx, gy, gz]` of a recording.
    pub fn imu(&self, scene: &str, recording: &str) -> Result<Vec<[f64; 7]>> {
        let path = Layout::imu_path(scene, recording);
        let (data, _) = self.v1_floats(&path, 7, "IMU rows [frame, ax, ay, az, gx, gy, gz]")?;
        Ok(data
            .chunks_exact(7)
            .map(|r| [r[0], r[1], r[2], r[3], r[4], r[5], r[6]])
            .collect())
    }

    /// v1 only: a (P, 3) float array of the v1 file (point positions, colours), as rows.
    pub(crate) fn v1_points(&self, path: &str, expected: &str) -> Result<Vec<[f64; 3]>> {
        let (data, _) = self.v1_floats(path, 3, expected)?;
        Ok(data.chunks_exact(3).map(|r| [r[0], r[1], r[2]]).collect())
    }

    fn v1_floats(&self, path: &str, cols: usize, expected: &str) -> Result<(Vec<f64>, Vec<usize>)> {
        if self.layout() != Layout::V1 {
            return Err(DataError::MissingDataset {
                file: self.meta.path().to_path_buf(),
                path: path.to_string(),
                expected: format!("{expected}; only the v1 layout stores it"),
            });
        }
        self.meta.read_floats(path, Shape::Cols(cols), expected)
    }
}

/// The numbers of the names `{prefix}{decimal}`, ascending; other names are skipped.
fn numbered(names: &[String], prefix: &str) -> Vec<usize> {
    let mut numbers: Vec<usize> = names
        .iter()
        .filter_map(|n| n.strip_prefix(prefix)?.parse().ok())
        .collect();
    numbers.sort_unstable();
    numbers
}
