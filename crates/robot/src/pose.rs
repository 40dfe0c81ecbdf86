//! Rigid transforms and URScript poses: `p[x, y, z, rx, ry, rz]`, a position in metres and a
//! rotation vector (axis times angle, radians) as the controller writes them.

use serde::{Deserialize, Serialize};

/// A 3-vector (metres or metres per second).
pub type Vec3 = [f64; 3];
/// A 3x3 rotation matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// `a + b`.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `s * a`.
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// The dot product.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The cross product.
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The Euclidean norm.
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// The distance between two points.
pub fn dist(a: Vec3, b: Vec3) -> f64 {
    norm(sub(a, b))
}

/// True when every component is finite.
pub fn finite(a: &[f64]) -> bool {
    a.iter().all(|v| v.is_finite())
}

/// A rigid transform: `p_out = rot * p_in + trans`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// The rotation, row-major.
    pub rot: Mat3,
    /// The translation (metres).
    pub trans: Vec3,
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Transform = Transform {
        rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        trans: [0.0; 3],
    };

    /// The composition `self * other` (apply `other` first).
    pub fn then(&self, other: &Transform) -> Transform {
        Transform {
            rot: mat_mul(&self.rot, &other.rot),
            trans: add(mat_vec(&self.rot, other.trans), self.trans),
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Transform {
        let rt = transpose(&self.rot);
        Transform {
            rot: rt,
            trans: scale(mat_vec(&rt, self.trans), -1.0),
        }
    }

    /// Maps a point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        add(mat_vec(&self.rot, p), self.trans)
    }

    /// The 4x4 homogeneous matrix, row-major.
    pub fn matrix(&self) -> [[f64; 4]; 4] {
        let r = &self.rot;
        let t = self.trans;
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }
}

/// A TCP pose as URScript writes it: position (m) and rotation vector (rad).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x, y, z in metres.
    pub pos: Vec3,
    /// rx, ry, rz: the rotation axis scaled by its angle.
    pub rotvec: Vec3,
}

impl Pose {
    /// From the six numbers of `p[x, y, z, rx, ry, rz]`.
    pub fn from_array(a: [f64; 6]) -> Pose {
        Pose {
            pos: [a[0], a[1], a[2]],
            rotvec: [a[3], a[4], a[5]],
        }
    }

    /// The six numbers of `p[x, y, z, rx, ry, rz]`.
    pub fn to_array(&self) -> [f64; 6] {
        let (p, r) = (self.pos, self.rotvec);
        [p[0], p[1], p[2], r[0], r[1], r[2]]
    }

    /// The pose as a transform (tool frame to base frame).
    pub fn transform(&self) -> Transform {
        Transform {
            rot: rotvec_to_mat(self.rotvec),
            trans: self.pos,
        }
    }

    /// The pose of a transform.
    pub fn from_transform(t: &Transform) -> Pose {
        Pose {
            pos: t.trans,
            rotvec: mat_to_rotvec(&t.rot),
        }
    }
}

/// `a * b`.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

/// `a * v`.
pub fn mat_vec(a: &Mat3, v: Vec3) -> Vec3 {
    [dot(a[0], v), dot(a[1], v), dot(a[2], v)]
}

/// The transpose.
pub fn transpose(a: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[j][i];
        }
    }
    m
}

/// Rodrigues: the rotation matrix of a rotation vector.
pub fn rotvec_to_mat(r: Vec3) -> Mat3 {
    let angle = norm(r);
    if angle < 1e-12 {
        // first order: I + [r]x
        return [[1.0, -r[2], r[1]], [r[2], 1.0, -r[0]], [-r[1], r[0], 1.0]];
    }
    let k = scale(r, 1.0 / angle);
    let (s, c) = angle.sin_cos();
    let v = 1.0 - c;
    [
        [
            c + k[0] * k[0] * v,
            k[0] * k[1] * v - k[2] * s,
            k[0] * k[2] * v + k[1] * s,
        ],
        [
            k[1] * k[0] * v + k[2] * s,
            c + k[1] * k[1] * v,
            k[1] * k[2] * v - k[0] * s,
        ],
        [
            k[2] * k[0] * v - k[1] * s,
            k[2] * k[1] * v + k[0] * s,
            c + k[2] * k[2] * v,
        ],
    ]
}

/// The rotation vector of a rotation matrix (angle in [0, pi]); stable near 0 and near pi.
pub fn mat_to_rotvec(m: &Mat3) -> Vec3 {
    let cos = ((m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let axis_sin = [m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]]; // 2 sin(angle) k
    let sin2 = norm(axis_sin);
    let angle = sin2.atan2(2.0 * cos);
    if angle < 1e-9 {
        return scale(axis_sin, 0.5);
    }
    if angle < std::f64::consts::PI - 1e-4 {
        return scale(axis_sin, angle / sin2);
    }
    // near pi: the axis from the symmetric part, its sign from the antisymmetric part
    let d = [m[0][0], m[1][1], m[2][2]];
    let i = (0..3).max_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(0);
    let mut k = [0.0; 3];
    k[i] = ((d[i] - cos) / (1.0 - cos)).max(0.0).sqrt();
    for j in 0..3 {
        if j != i {
            k[j] = (m[i][j] + m[j][i]) / (2.0 * (1.0 - cos) * k[i]);
        }
    }
    let k = scale(k, 1.0 / norm(k));
    // within 1e-9 of pi both signs are the same rotation (to 2e-9 rad): the one with its
    // largest component positive, so that the same orientation always prints the same
    let sign = if std::f64::consts::PI - angle < 1e-9 {
        if k[i] < 0.0 { -1.0 } else { 1.0 }
    } else if dot(k, axis_sin) < 0.0 {
        -1.0
    } else {
        1.0
    };
    scale(k, sign * angle)
}

/// The angle (rad) of the rotation taking `a` to `b`.
pub fn rotation_angle(a: &Mat3, b: &Mat3) -> f64 {
    norm(mat_to_rotvec(&mat_mul(&transpose(a), b)))
}

/// The rotation of a unit quaternion (x, y, z, w).
pub fn quat_to_mat(q: [f64; 4]) -> Mat3 {
    let [x, y, z, w] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}
