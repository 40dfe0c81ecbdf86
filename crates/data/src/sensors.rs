//! v1 extra sensors: IMU rows per clip step (the reference's row rule) and coloured point clouds;
//! the point-cloud models' per-frame inputs ([`sampling`], [`motion`]).

mod motion;
mod sampling;

pub use motion::MOTION_FEATURES;
pub use sampling::{DrawSeed, PointCloudConfig, PointSampling, SampledCloud};

use crate::dataset::Dataset;
use crate::errors::{DataError, Result};
use crate::layout::Layout;
use crate::types::Clip;

/// One frame's point cloud (v1): positions and colours, one row per point.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud {
    /// (P, 3) positions.
    pub xyz: Vec<[f64; 3]>,
    /// (P, 3) colours, as stored.
    pub color: Vec<[f64; 3]>,
}

/// The IMU row the reference uses for `frame`: the last row of the first run of rows whose
/// frame number equals `frame`, or the first row when no row has that frame (None: no rows).
pub fn imu_row_for_frame(rows: &[[f64; 7]], frame: usize) -> Option<[f64; 7]> {
    let wanted = frame as f64;
    let Some(first) = rows.iter().position(|r| r[0] == wanted) else {
        return rows.first().copied();
    };
    let run = rows[first..].iter().take_while(|r| r[0] == wanted).count();
    Some(rows[first + run - 1])
}

impl Dataset {
    /// v1: the IMU row of every step i of `clip`, chosen for frame s+i (the odometry index,
    /// not the colour frame s+1+i) by [`imu_row_for_frame`].
    pub fn clip_imu(&self, clip: &Clip) -> Result<Vec<[f64; 7]>> {
        let rows = self.imu(&clip.scene, &clip.recording)?;
        (clip.start..clip.end)
            .map(|frame| {
                imu_row_for_frame(&rows, frame).ok_or_else(|| DataError::BadValue {
                    file: self.annotations_file().to_path_buf(),
                    path: Layout::imu_path(&clip.scene, &clip.recording),
                    problem: "no rows".to_string(),
                    expected: "at least one IMU row".to_string(),
                })
            })
            .collect()
    }

    /// v1: the point cloud of colour frame `frame` (positions and colours, same point count).
    pub fn pointcloud(&self, scene: &str, recording: &str, frame: usize) -> Result<PointCloud> {
        let xyz = self.v1_points(
            &Layout::pointxyz_path(scene, recording, frame),
            "point positions (P, 3)",
        )?;
        let color_path = Layout::pointcolor_path(scene, recording, frame);
        let color = self.v1_points(&color_path, "point colours (P, 3)")?;
        if color.len() != xyz.len() {
            return Err(DataError::WrongShape {
                file: self.annotations_file().to_path_buf(),
                path: color_path,
                expected: format!(
                    "({}, 3), one colour per point of pointxyz{frame}",
                    xyz.len()
                ),
                found: vec![color.len(), 3],
            });
        }
        Ok(PointCloud { xyz, color })
    }
}

#[cfg(test)]
mod tests {
    use super::imu_row_for_frame;

    fn row(frame: f64, tag: f64) -> [f64; 7] {
        [frame, tag, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    #[test]
    fn last_row_of_first_run() {
        let rows = [
            row(1.0, 10.0),
            row(2.0, 20.0),
            row(2.0, 21.0),
            row(2.0, 22.0),
            row(3.0, 30.0),
            row(2.0, 23.0),
        ];
        assert_eq!(imu_row_for_frame(&rows, 2).map(|r| r[1]), Some(22.0));
        assert_eq!(imu_row_for_frame(&rows, 3).map(|r| r[1]), Some(30.0));
        assert_eq!(imu_row_for_frame(&rows, 1).map(|r| r[1]), Some(10.0));
    }

    #[test]
    fn missing_frame_uses_first_row_and_empty_is_none() {
        let rows = [row(5.0, 50.0), row(6.0, 60.0)];
        assert_eq!(imu_row_for_frame(&rows, 9).map(|r| r[1]), Some(50.0));
        assert_eq!(imu_row_for_frame(&[], 1), None);
    }
}
