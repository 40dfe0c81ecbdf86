//! The point-cloud models' motion vector of each clip step: the 12 numbers of the step's own 3x4
//! odometry matrix (row-major, not chained), then the 6 IMU values of the step's row.

use crate::dataset::Dataset;
use crate::errors::{DataError, Result};
use crate::layout::Layout;
use crate::types::Clip;

use super::imu_row_for_frame;

/// Width of the motion vector.
pub const MOTION_FEATURES: usize = 18;

impl Dataset {
    /// v1: the motion vector of every step i of `clip`: `odometry{s+i}`'s first three rows, then
    /// the IMU row of frame s+i by [`imu_row_for_frame`]. A frame with no IMU row of its own is an
    /// error naming the file, the IMU path and the frame (the reference silently takes row 0).
    pub fn clip_motion(&self, clip: &Clip) -> Result<Vec<[f32; MOTION_FEATURES]>> {
        let rows = self.imu(&clip.scene, &clip.recording)?;
        (clip.start..clip.end)
            .map(|frame| {
                let odometry = self.odometry(&clip.scene, &clip.recording, frame)?;
                let imu = imu_row_for_frame(&rows, frame)
                    .filter(|row| row[0] == frame as f64)
                    .ok_or_else(|| DataError::BadValue {
                        file: self.annotations_file().to_path_buf(),
                        path: Layout::imu_path(&clip.scene, &clip.recording),
                        problem: format!("no IMU row for frame {frame}"),
                        expected: format!("a row whose first column is {frame}"),
                    })?;
                let mut motion = [0.0f32; MOTION_FEATURES];
                let values = odometry[..3].iter().flatten().chain(&imu[1..]);
                motion
                    .iter_mut()
                    .zip(values)
                    .for_each(|(m, &v)| *m = v as f32);
                Ok(motion)
            })
            .collect()
    }
}
