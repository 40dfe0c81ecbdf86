//! The limits every command is held to: the workspace box, the TCP speed and acceleration (the
//! joint limits live with the arm in [`crate::kinematics::Arm`]).

use serde::{Deserialize, Serialize};

use crate::pose::Vec3;

/// An axis-aligned box in the robot's base frame (metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Workspace {
    /// The lower corner.
    pub min: Vec3,
    /// The upper corner.
    pub max: Vec3,
}

impl Workspace {
    /// True when `p` is finite and inside the box (boundary included).
    pub fn contains(&self, p: Vec3) -> bool {
        (0..3).all(|i| p[i].is_finite() && p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// Cartesian limits of the TCP.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// The box the TCP must stay in.
    pub workspace: Workspace,
    /// The largest TCP speed (m/s).
    pub max_tcp_speed: f64,
    /// The largest TCP acceleration (m/s^2).
    pub max_tcp_accel: f64,
}

impl Default for Limits {
    /// A UR10e on a table: a box in front of and around the base, off the table by 2 cm, out of
    /// the column above the base (a shoulder singularity), 1 m/s and 2.5 m/s^2.
    fn default() -> Limits {
        Limits {
            workspace: Workspace {
                min: [-0.8, -1.1, 0.02],
                max: [0.8, -0.3, 1.2],
            },
            max_tcp_speed: 1.0,
            max_tcp_accel: 2.5,
        }
    }
}
