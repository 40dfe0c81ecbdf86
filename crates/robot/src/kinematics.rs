//! UR e-Series kinematics from Universal Robots' published DH parameters: forward kinematics
//! (the product of the six standard-DH link transforms), the analytic inverse (up to eight
//! solutions, the one nearest the current joints chosen), joint position and speed limits.

use std::f64::consts::{FRAC_PI_2, PI};

use serde::{Deserialize, Serialize};

use crate::pose::{Mat3, Pose, Transform, cross, dot, norm, sub, transpose};

/// The UR e-Series arms: one parameter set each of the same code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// UR3e.
    Ur3e,
    /// UR5e.
    Ur5e,
    /// UR10e (the paper's arm).
    Ur10e,
    /// UR16e.
    Ur16e,
}

/// One arm's DH table (standard convention: Rz(theta) Tz(d) Tx(a) Rx(alpha)) and limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Arm {
    /// Which arm.
    pub model: Model,
    /// Link lengths a (m).
    pub a: [f64; 6],
    /// Link offsets d (m).
    pub d: [f64; 6],
    /// Link twists alpha (rad).
    pub alpha: [f64; 6],
    /// Joint position limits, symmetric: |q_i| <= q_max[i] (rad).
    pub q_max: [f64; 6],
    /// Joint speed limits (rad/s).
    pub qd_max: [f64; 6],
}

const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
const DEG: f64 = PI / 180.0;
/// Every e-Series joint turns +-360 degrees.
const Q_MAX: [f64; 6] = [2.0 * PI; 6];

impl Arm {
    /// The published parameter set of `model`.
    pub fn new(model: Model) -> Arm {
        let (a, d, qd_max) = match model {
            Model::Ur3e => (
                [0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0],
                [0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921],
                [180.0, 180.0, 180.0, 360.0, 360.0, 360.0],
            ),
            Model::Ur5e => (
                [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
                [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
                [180.0; 6],
            ),
            Model::Ur10e => (
                [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0],
                [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
                [120.0, 120.0, 180.0, 180.0, 180.0, 180.0],
            ),
            Model::Ur16e => (
                [0.0, -0.4784, -0.36, 0.0, 0.0, 0.0],
                [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
                [120.0, 120.0, 180.0, 180.0, 180.0, 180.0],
            ),
        };
        Arm {
            model,
            a,
            d,
            alpha: ALPHA,
            q_max: Q_MAX,
            qd_max: qd_max.map(|v| v * DEG),
        }
    }

    /// The UR10e.
    pub fn ur10e() -> Arm {
        Arm::new(Model::Ur10e)
    }

    /// The transform of link `i` at joint angle `theta`.
    pub fn link(&self, i: usize, theta: f64) -> Transform {
        let (st, ct) = theta.sin_cos();
        let (sa, ca) = self.alpha[i].sin_cos();
        Transform {
            rot: [
                [ct, -st * ca, st * sa],
                [st, ct * ca, -ct * sa],
                [0.0, sa, ca],
            ],
            trans: [self.a[i] * ct, self.a[i] * st, self.d[i]],
        }
    }

    /// The flange (TCP with no tool offset) in the base frame.
    pub fn fk(&self, q: &[f64; 6]) -> Transform {
        (0..6).fold(Transform::IDENTITY, |t, i| t.then(&self.link(i, q[i])))
    }

    /// The TCP pose of `q` as URScript writes it.
    pub fn fk_pose(&self, q: &[f64; 6]) -> Pose {
        Pose::from_transform(&self.fk(q))
    }

    /// Every solution of the inverse kinematics of `target` (up to eight), each joint in
    /// (-pi, pi]. At the wrist singularity (sin q5 = 0) q6 is taken from `q6_hint`.
    pub fn ik(&self, target: &Transform, q6_hint: f64) -> Vec<[f64; 6]> {
        let (a, d) = (self.a, self.d);
        let r = &target.rot;
        let z6 = [r[0][2], r[1][2], r[2][2]];
        let x6 = [r[0][0], r[1][0], r[2][0]];
        let y6 = [r[0][1], r[1][1], r[2][1]];
        let p05 = sub(target.trans, crate::pose::scale(z6, d[5]));
        let rho = p05[0].hypot(p05[1]);
        if !rho.is_finite() || rho < d[3].abs() {
            return Vec::new();
        }
        let psi = p05[1].atan2(p05[0]);
        let phi = (d[3] / rho).clamp(-1.0, 1.0).asin();
        let mut out = Vec::with_capacity(8);
        for q1 in [psi + phi, psi + PI - phi] {
            let (s1, c1) = q1.sin_cos();
            // joint 2's axis, the normal of the arm's plane
            let z1 = [s1, -c1, 0.0];
            let c5 = dot(z6, z1).clamp(-1.0, 1.0);
            let q5a = c5.acos();
            for q5 in [q5a, -q5a] {
                let s5 = q5.sin();
                let q6 = if s5.abs() < 1e-10 {
                    q6_hint
                } else {
                    (-dot(z1, y6) / s5).atan2(dot(z1, x6) / s5)
                };
                // T14 = T01^-1 * T * T56^-1 * T45^-1
                let t14 = self
                    .link(0, q1)
                    .inverse()
                    .then(target)
                    .then(&self.link(5, q6).inverse())
                    .then(&self.link(4, q5).inverse());
                let (px, py) = (t14.trans[0], t14.trans[1]);
                let c3 = (px * px + py * py - a[1] * a[1] - a[2] * a[2]) / (2.0 * a[1] * a[2]);
                if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&c3) {
                    continue;
                }
                let q3a = c3.clamp(-1.0, 1.0).acos();
                for q3 in [q3a, -q3a] {
                    let q2 = py.atan2(px) - (a[2] * q3.sin()).atan2(a[1] + a[2] * q3.cos());
                    let q234 = t14.rot[1][0].atan2(t14.rot[0][0]);
                    let q4 = q234 - q2 - q3;
                    out.push([q1, q2, q3, q4, q5, q6].map(wrap));
                }
            }
        }
        out
    }

    /// The inverse solution nearest `current` (each joint moved by a multiple of 2 pi to its
    /// representative nearest `current` within the limits), or None when no solution is within
    /// the joint limits.
    pub fn ik_nearest(&self, target: &Transform, current: &[f64; 6]) -> Option<[f64; 6]> {
        self.ik(target, current[5])
            .into_iter()
            .filter_map(|q| self.nearest_representative(&q, current))
            .min_by(|x, y| joint_distance(x, current).total_cmp(&joint_distance(y, current)))
    }

    /// `q` with each joint shifted by multiples of 2 pi to lie nearest `current`, within limits.
    fn nearest_representative(&self, q: &[f64; 6], current: &[f64; 6]) -> Option<[f64; 6]> {
        let mut out = [0.0; 6];
        for i in 0..6 {
            let base = q[i] + 2.0 * PI * ((current[i] - q[i]) / (2.0 * PI)).round();
            out[i] = [base, base - 2.0 * PI, base + 2.0 * PI]
                .into_iter()
                .filter(|v| v.abs() <= self.q_max[i])
                .min_by(|x, y| (x - current[i]).abs().total_cmp(&(y - current[i]).abs()))?;
        }
        Some(out)
    }

    /// True when every joint is within its position limit.
    pub fn within_limits(&self, q: &[f64; 6]) -> bool {
        q.iter()
            .zip(self.q_max)
            .all(|(v, m)| v.is_finite() && v.abs() <= m)
    }
}

/// The largest absolute joint difference.
pub fn joint_distance(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// An angle wrapped into (-pi, pi].
pub fn wrap(x: f64) -> f64 {
    let y = x.rem_euclid(2.0 * PI);
    if y > PI { y - 2.0 * PI } else { y }
}

/// Position and orientation error between two transforms: (metres, radians).
pub fn pose_error(a: &Transform, b: &Transform) -> (f64, f64) {
    (
        norm(sub(a.trans, b.trans)),
        crate::pose::rotation_angle(&a.rot, &b.rot),
    )
}

/// A tool orientation pointing straight down (the flange's z axis along -z of the base, its x
/// axis along +x), the orientation the behaviours keep.
pub fn tool_down() -> Mat3 {
    let x = [1.0, 0.0, 0.0];
    let z = [0.0, 0.0, -1.0];
    // columns x, y = z cross x, z
    transpose(&[x, cross(z, x), z])
}
