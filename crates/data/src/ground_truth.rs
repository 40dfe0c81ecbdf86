//! Per-frame ground truth from chained odometry, in f64 (DATASET.md):
//! O_i = odometry[s] * ... * odometry[s+i], P_i = (O_i^-1 [x, y, z, 1])[0..3].
//!
//! The inverse is general, not rigid: P_i is the solution q of O_i q = [x, y, z, 1] by
//! Gaussian elimination with partial pivoting (what `np.linalg.inv(O) @ p` computes up to
//! rounding), so matrices that are only nearly rigid are treated as the reference treats them.

use crate::dataset::Dataset;
use crate::errors::{DataError, Result};
use crate::types::Clip;

/// A 4x4 matrix, row-major.
pub type Mat4 = [[f64; 4]; 4];

/// The 4x4 product a * b.
pub fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut c = [[0.0; 4]; 4];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// The solution q of m q = b (None when m is singular).
pub fn solve4(m: &Mat4, b: [f64; 4]) -> Option<[f64; 4]> {
    let mut a = [[0.0; 5]; 4];
    for i in 0..4 {
        a[i][..4].copy_from_slice(&m[i]);
        a[i][4] = b[i];
    }
    for col in 0..4 {
        let pivot = (col..4).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[pivot][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, pivot);
        let pivot_row = a[col];
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot_row[col];
                for (v, p) in row.iter_mut().zip(&pivot_row).skip(col) {
                    *v -= f * p;
                }
            }
        }
    }
    Some([
        a[0][4] / a[0][0],
        a[1][4] / a[1][1],
        a[2][4] / a[2][2],
        a[3][4] / a[3][3],
    ])
}

/// The target seen from each step: for step i, (O_i^-1 [target, 1])[0..3] with O_i the
/// product of `odometry[0..=i]`. Err(i) names the first step whose O_i is singular.
pub fn chain_ground_truth(
    odometry: &[Mat4],
    target: [f64; 3],
) -> std::result::Result<Vec<[f64; 3]>, usize> {
    let p = [target[0], target[1], target[2], 1.0];
    let mut o: Mat4 = std::array::from_fn(|i| std::array::from_fn(|j| f64::from(i == j)));
    odometry
        .iter()
        .enumerate()
        .map(|(i, step)| {
            o = mat_mul(&o, step);
            let q = solve4(&o, p).ok_or(i)?;
            Ok([q[0], q[1], q[2]])
        })
        .collect()
}

impl Dataset {
    /// Per-frame ground truth of `clip`: one point per colour frame start+1 ..= end.
    pub fn ground_truth(&self, clip: &Clip) -> Result<Vec<[f64; 3]>> {
        if clip.end <= clip.start {
            return Err(DataError::BadAnnotation {
                file: self.annotations_file().to_path_buf(),
                path: crate::Layout::annotation_path(&clip.split, &clip.scene, &clip.recording),
                row: clip.row,
                reason: format!(
                    "clip {}..{} has no frames (expected end > start)",
                    clip.start, clip.end
                ),
            });
        }
        let odometry = self.clip_odometry(clip)?;
        chain_ground_truth(&odometry, clip.target).map_err(|i| DataError::BadValue {
            file: self.annotations_file().to_path_buf(),
            path: self.odometry_path(&clip.scene, &clip.recording, clip.start + i),
            problem: format!("the chained odometry product up to here is singular (step {i})"),
            expected: "invertible (rigid) transforms".to_string(),
        })
    }

    /// The camera of each step of `clip` in the frame its target is given in (colour frame
    /// `start`): for step i, O_i = odometry[start] ... odometry[start + i], which maps a point of
    /// colour frame start+1+i into frame `start` (the inverse of what [`Self::ground_truth`] applies).
    pub fn clip_poses(&self, clip: &Clip) -> Result<Vec<Mat4>> {
        let mut o: Mat4 = std::array::from_fn(|i| std::array::from_fn(|j| f64::from(i == j)));
        Ok(self
            .clip_odometry(clip)?
            .iter()
            .map(|step| {
                o = mat_mul(&o, step);
                o
            })
            .collect())
    }

    /// The odometry steps start..end of `clip`.
    fn clip_odometry(&self, clip: &Clip) -> Result<Vec<Mat4>> {
        (clip.start..clip.end)
            .map(|k| self.odometry(&clip.scene, &clip.recording, k))
            .collect()
    }
}
