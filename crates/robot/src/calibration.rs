//! From the camera frame to the robot base: a calibration file (a 4x4 matrix as text or JSON,
//! or the xyz + quaternion YAML of MoveIt / easy_handeye hand-eye calibration) and an optional
//! stream of head poses (JSON lines `{"t": s, "matrix": [[4x4]]}`), the camera moving with the
//! wearer's head.

use std::path::{Path, PathBuf};

use crate::pose::{Transform, Vec3, finite, mat_mul, quat_to_mat, transpose};

/// A malformed calibration or head-pose file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct CalibrationError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong (and where).
    pub message: String,
}

fn err(path: &Path, message: impl Into<String>) -> CalibrationError {
    CalibrationError {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// A 4x4 homogeneous matrix checked to be a rigid transform.
pub fn from_matrix(m: &[[f64; 4]; 4]) -> Result<Transform, String> {
    if !m.iter().all(|r| finite(r)) {
        return Err("the matrix has a non-finite entry".into());
    }
    let last = m[3];
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(format!("the last row is {last:?}, not [0, 0, 0, 1]"));
    }
    let rot = [
        [m[0][0], m[0][1], m[0][2]],
        [m[1][0], m[1][1], m[1][2]],
        [m[2][0], m[2][1], m[2][2]],
    ];
    let rtr = mat_mul(&transpose(&rot), &rot);
    let off: f64 = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| (rtr[i][j] - (i == j) as u8 as f64).abs())
        .fold(0.0, f64::max);
    let det = rot[0][0] * (rot[1][1] * rot[2][2] - rot[1][2] * rot[2][1])
        - rot[0][1] * (rot[1][0] * rot[2][2] - rot[1][2] * rot[2][0])
        + rot[0][2] * (rot[1][0] * rot[2][1] - rot[1][1] * rot[2][0]);
    if off > 1e-6 || det < 0.0 {
        return Err(format!(
            "the 3x3 block is not a rotation (|R^T R - I| = {off:.2e}, det = {det:.3})"
        ));
    }
    Ok(Transform {
        rot,
        trans: [m[0][3], m[1][3], m[2][3]],
    })
}

/// The transform of a position and a quaternion (x, y, z, w), normalised when within 1e-3 of unit.
pub fn from_xyz_quat(xyz: Vec3, q: [f64; 4]) -> Result<Transform, String> {
    if !finite(&xyz) || !finite(&q) {
        return Err("non-finite translation or quaternion".into());
    }
    let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
    if (n - 1.0).abs() > 1e-3 {
        return Err(format!("the quaternion's norm is {n}, not 1"));
    }
    Ok(Transform {
        rot: quat_to_mat(q.map(|v| v / n)),
        trans: xyz,
    })
}

/// Reads a calibration file: the camera (or head-pose reference) frame to the robot base.
/// `.yaml`/`.yml`: MoveIt hand-eye (`x y z qx qy qz qw`, under `transformation:` or at the top,
/// or `translation: {x, y, z}` with `rotation: {x, y, z, w}`); `.json`: a 4x4 array or
/// `{"matrix": 4x4}`; anything else: 16 numbers, row by row.
pub fn load(path: &Path) -> Result<Transform, CalibrationError> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "yaml" | "yml" => yaml(&text).map_err(|m| err(path, m)),
        "json" => {
            let v: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| err(path, format!("not JSON: {e}")))?;
            let m = v.get("matrix").unwrap_or(&v);
            let m: [[f64; 4]; 4] = serde_json::from_value(m.clone())
                .map_err(|e| err(path, format!("not a 4x4 matrix: {e}")))?;
            from_matrix(&m).map_err(|m| err(path, m))
        }
        _ => {
            let nums: Vec<f64> = text
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|s| !s.is_empty())
                .map(|s| {
                    s.parse::<f64>()
                        .map_err(|_| err(path, format!("{s:?} is not a number")))
                })
                .collect::<Result<_, _>>()?;
            if nums.len() != 16 {
                return Err(err(
                    path,
                    format!("{} numbers, a 4x4 matrix needs 16", nums.len()),
                ));
            }
            let m: [[f64; 4]; 4] =
                std::array::from_fn(|r| std::array::from_fn(|c| nums[4 * r + c]));
            from_matrix(&m).map_err(|m| err(path, m))
        }
    }
}

/// The small YAML subset hand-eye files use: `key: number` lines, nested by indentation.
fn yaml(text: &str) -> Result<Transform, String> {
    // (dotted path, value) of every scalar line
    let mut stack: Vec<(usize, String)> = Vec::new();
    let mut values: Vec<(String, f64)> = Vec::new();
    for (no, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("");
        if line.trim().is_empty() || line.trim() == "---" {
            continue;
        }
        let indent = line.len() - line.trim_start().len();
        let Some((key, value)) = line.trim().split_once(':') else {
            return Err(format!("line {}: expected 'key: value'", no + 1));
        };
        while stack.last().is_some_and(|(i, _)| *i >= indent) {
            stack.pop();
        }
        let key = key.trim().trim_matches(['"', '\'']).to_string();
        let value = value.trim();
        if value.is_empty() {
            stack.push((indent, key));
            continue;
        }
        let full = stack
            .iter()
            .map(|(_, k)| k.as_str())
            .chain([key.as_str()])
            .collect::<Vec<_>>()
            .join(".");
        if let Ok(x) = value.parse::<f64>() {
            values.push((full, x));
        }
    }
    let get = |names: &[&str]| -> Option<f64> {
        names.iter().find_map(|n| {
            values
                .iter()
                .find(|(k, _)| k == n || k.ends_with(&format!(".{n}")))
                .map(|v| v.1)
        })
    };
    let need = |names: &[&str]| get(names).ok_or(format!("no '{}' in the YAML", names[0]));
    let xyz = [
        need(&["translation.x", "transformation.x", "x"])?,
        need(&["translation.y", "transformation.y", "y"])?,
        need(&["translation.z", "transformation.z", "z"])?,
    ];
    let q = [
        need(&["rotation.x", "qx"])?,
        need(&["rotation.y", "qy"])?,
        need(&["rotation.z", "qz"])?,
        need(&["rotation.w", "qw"])?,
    ];
    from_xyz_quat(xyz, q)
}

/// Head poses over time: the camera frame to the calibration's reference frame.
#[derive(Clone, Debug, Default)]
pub struct HeadPoses {
    poses: Vec<(f64, Transform)>,
}

impl HeadPoses {
    /// Reads JSON lines `{"t": seconds, "matrix": [[4x4]]}` (in time order).
    pub fn load(path: &Path) -> Result<HeadPoses, CalibrationError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| err(path, format!("cannot read: {e}")))?;
        #[derive(serde::Deserialize)]
        struct Line {
            t: f64,
            matrix: [[f64; 4]; 4],
        }
        let mut poses: Vec<(f64, Transform)> = Vec::new();
        for (no, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let at = |m: String| err(path, format!("line {}: {m}", no + 1));
            let l: Line = serde_json::from_str(line).map_err(|e| at(e.to_string()))?;
            if !l.t.is_finite() || poses.last().is_some_and(|(t, _)| *t > l.t) {
                return Err(at(format!("time {} out of order", l.t)));
            }
            poses.push((l.t, from_matrix(&l.matrix).map_err(at)?));
        }
        Ok(HeadPoses { poses })
    }

    /// The newest head pose at or before `t`.
    pub fn at(&self, t: f64) -> Option<&Transform> {
        let k = self.poses.partition_point(|(pt, _)| *pt <= t);
        k.checked_sub(1).map(|k| &self.poses[k].1)
    }
}

/// Camera frame to robot base: the calibration, through the head pose when there is a stream.
#[derive(Clone, Debug)]
pub struct CameraToBase {
    /// The calibration (camera or head reference frame to base).
    pub calibration: Transform,
    /// The head poses, if the camera moves.
    pub head: Option<HeadPoses>,
}

impl CameraToBase {
    /// The point `p` (camera frame at time `t`) in the base frame; None when there is a head pose
    /// stream but no pose at or before `t`.
    pub fn map(&self, t: f64, p: Vec3) -> Option<Vec3> {
        match &self.head {
            None => Some(self.calibration.apply(p)),
            Some(h) => h.at(t).map(|head| self.calibration.then(head).apply(p)),
        }
    }
}
