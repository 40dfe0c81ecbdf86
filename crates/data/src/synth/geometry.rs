//! Small f64 vector and rigid-pose algebra for the synthetic scenes (world: x right, y forward, z up).

use std::ops::{Add, Mul, Neg, Sub};

/// A 3-vector in metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// Shorthand constructor.
pub const fn v3(x: f64, y: f64, z: f64) -> Vec3 {
    Vec3 { x, y, z }
}

impl Vec3 {
    /// Dot product.
    pub fn dot(self, o: Vec3) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Cross product.
    pub fn cross(self, o: Vec3) -> Vec3 {
        v3(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// Euclidean length.
    pub fn norm(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// Unit vector in the same direction (zero stays zero).
    pub fn normalized(self) -> Vec3 {
        let n = self.norm();
        if n > 0.0 { self * (1.0 / n) } else { self }
    }

    /// Linear interpolation from self (a = 0) to o (a = 1).
    pub fn lerp(self, o: Vec3, a: f64) -> Vec3 {
        self + (o - self) * a
    }

    /// As an array.
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    fn add(self, o: Vec3) -> Vec3 {
        v3(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl Sub for Vec3 {
    type Output = Vec3;
    fn sub(self, o: Vec3) -> Vec3 {
        v3(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl Mul<f64> for Vec3 {
    type Output = Vec3;
    fn mul(self, s: f64) -> Vec3 {
        v3(self.x * s, self.y * s, self.z * s)
    }
}

impl Neg for Vec3 {
    type Output = Vec3;
    fn neg(self) -> Vec3 {
        v3(-self.x, -self.y, -self.z)
    }
}

/// A rotation matrix stored by columns (the images of the x, y, z axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rot3 {
    pub cols: [Vec3; 3],
}

impl Rot3 {
    /// Rotation by `angle` radians about the unit `axis` (Rodrigues).
    pub fn axis_angle(axis: Vec3, angle: f64) -> Rot3 {
        let k = axis.normalized();
        let (s, c) = angle.sin_cos();
        let rot = |v: Vec3| v * c + k.cross(v) * s + k * (k.dot(v) * (1.0 - c));
        Rot3 {
            cols: [
                rot(v3(1.0, 0.0, 0.0)),
                rot(v3(0.0, 1.0, 0.0)),
                rot(v3(0.0, 0.0, 1.0)),
            ],
        }
    }

    /// R v.
    pub fn apply(&self, v: Vec3) -> Vec3 {
        self.cols[0] * v.x + self.cols[1] * v.y + self.cols[2] * v.z
    }

    /// R^T v.
    pub fn apply_inverse(&self, v: Vec3) -> Vec3 {
        v3(
            self.cols[0].dot(v),
            self.cols[1].dot(v),
            self.cols[2].dot(v),
        )
    }

    /// R^T.
    pub fn transpose(&self) -> Rot3 {
        let c = &self.cols;
        Rot3 {
            cols: [
                v3(c[0].x, c[1].x, c[2].x),
                v3(c[0].y, c[1].y, c[2].y),
                v3(c[0].z, c[1].z, c[2].z),
            ],
        }
    }

    /// self * o.
    pub fn compose(&self, o: &Rot3) -> Rot3 {
        Rot3 {
            cols: [
                self.apply(o.cols[0]),
                self.apply(o.cols[1]),
                self.apply(o.cols[2]),
            ],
        }
    }
}

/// A rigid transform p -> R p + t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub r: Rot3,
    pub t: Vec3,
}

impl Pose {
    /// Applies the transform to a point.
    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.r.apply(p) + self.t
    }

    /// Applies the inverse transform to a point.
    pub fn apply_inverse(&self, p: Vec3) -> Vec3 {
        self.r.apply_inverse(p - self.t)
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let r = self.r.transpose();
        Pose {
            r,
            t: -r.apply(self.t),
        }
    }

    /// self * o (apply o first).
    pub fn compose(&self, o: &Pose) -> Pose {
        Pose {
            r: self.r.compose(&o.r),
            t: self.apply(o.t),
        }
    }

    /// Row-major homogeneous 4x4 matrix.
    pub fn to_matrix(self) -> [[f64; 4]; 4] {
        let c = &self.r.cols;
        [
            [c[0].x, c[1].x, c[2].x, self.t.x],
            [c[0].y, c[1].y, c[2].y, self.t.y],
            [c[0].z, c[1].z, c[2].z, self.t.z],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_inverse_and_compose_agree() {
        let a = Pose {
            r: Rot3::axis_angle(v3(0.3, -1.0, 0.2), 0.7),
            t: v3(0.1, -0.4, 1.2),
        };
        let b = Pose {
            r: Rot3::axis_angle(v3(1.0, 0.5, 0.0), -0.3),
            t: v3(-0.2, 0.3, 0.05),
        };
        let p = v3(0.5, -0.25, 2.0);
        let q = a.compose(&b).apply(p);
        let q2 = a.apply(b.apply(p));
        assert!((q - q2).norm() < 1e-12);
        assert!((a.inverse().apply(a.apply(p)) - p).norm() < 1e-12);
        assert!((a.apply_inverse(a.apply(p)) - p).norm() < 1e-12);
        // A quarter turn about z maps x to y.
        let r = Rot3::axis_angle(v3(0.0, 0.0, 1.0), std::f64::consts::FRAC_PI_2);
        assert!((r.apply(v3(1.0, 0.0, 0.0)) - v3(0.0, 1.0, 0.0)).norm() < 1e-12);
    }
}
