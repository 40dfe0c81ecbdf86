//! The checks every command passes before it is sent: finite numbers, the TCP speed and
//! acceleration limits, the workspace box, and the joint limits through the inverse kinematics
//! along the whole motion (joint positions and the joint speeds the motion needs).

use crate::kinematics::{Arm, joint_distance};
use crate::limits::Limits;
use crate::pose::{Transform, Vec3, add, dist, finite, norm, scale, sub};
use crate::script::Command;
use crate::sim::RobotState;

/// Why a command was not sent.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("guard: {command}: {reason}")]
pub struct GuardError {
    /// The command's URScript line.
    pub command: String,
    /// Why it was held back.
    pub reason: String,
}

/// The guards of one arm and its limits.
#[derive(Clone, Copy, Debug)]
pub struct Guards {
    /// The arm.
    pub arm: Arm,
    /// The limits.
    pub limits: Limits,
}

/// Points checked along a straight line.
const SAMPLES: usize = 24;

impl Guards {
    /// Ok when `cmd`, started from `state`, stays within every limit.
    pub fn check(&self, cmd: &Command, state: &RobotState) -> Result<(), GuardError> {
        self.reason(cmd, state).map_err(|reason| GuardError {
            command: cmd.to_string(),
            reason,
        })
    }

    fn reason(&self, cmd: &Command, state: &RobotState) -> Result<(), String> {
        let lim = &self.limits;
        let accel = match cmd {
            Command::MoveL { a, .. } | Command::SpeedL { a, .. } | Command::StopL { a } => *a,
        };
        if !(accel.is_finite() && accel > 0.0 && accel <= lim.max_tcp_accel) {
            return Err(format!(
                "acceleration {accel} outside (0, {}] m/s^2",
                lim.max_tcp_accel
            ));
        }
        let current = Transform {
            rot: crate::pose::rotvec_to_mat([
                state.actual_tcp_pose[3],
                state.actual_tcp_pose[4],
                state.actual_tcp_pose[5],
            ]),
            trans: state.tcp(),
        };
        match *cmd {
            Command::StopL { .. } => Ok(()),
            Command::MoveL { pose, v, .. } => {
                if !finite(&pose.to_array()) {
                    return Err("non-finite target".into());
                }
                if !(v > 0.0 && v <= lim.max_tcp_speed) {
                    return Err(format!("speed {v} outside (0, {}] m/s", lim.max_tcp_speed));
                }
                let goal = pose.transform();
                self.line(&current, &goal, v, &state.actual_q)
            }
            Command::SpeedL { xd, a, t } => {
                if !(finite(&xd) && t.is_finite() && t > 0.0) {
                    return Err("non-finite velocity or time".into());
                }
                let lin: Vec3 = [xd[0], xd[1], xd[2]];
                let speed = norm(lin);
                if speed > lim.max_tcp_speed {
                    return Err(format!("speed {speed} over {} m/s", lim.max_tcp_speed));
                }
                if norm([xd[3], xd[4], xd[5]]) > 0.0 {
                    return Err("rotating speedl is not used".into());
                }
                // the farthest the TCP goes: t at speed plus the stop
                let reach = speed * t + speed * speed / (2.0 * a);
                let end = Transform {
                    rot: current.rot,
                    trans: add(
                        current.trans,
                        scale(lin, if speed > 0.0 { reach / speed } else { 0.0 }),
                    ),
                };
                self.line(&current, &end, speed.max(1e-3), &state.actual_q)
            }
        }
    }

    /// The straight line from `from` to `to` at speed `v`: inside the box, IK within the joint
    /// limits at every sample, joint speeds within their limits.
    fn line(&self, from: &Transform, to: &Transform, v: f64, q0: &[f64; 6]) -> Result<(), String> {
        let ws = &self.limits.workspace;
        if !ws.contains(to.trans) {
            return Err(format!(
                "target {:?} outside the workspace box {:?}..{:?}",
                to.trans, ws.min, ws.max
            ));
        }
        let length = dist(from.trans, to.trans);
        let dt = length / SAMPLES as f64 / v;
        let mut q = *q0;
        for k in 1..=SAMPLES {
            let f = k as f64 / SAMPLES as f64;
            let p = Transform {
                rot: to.rot,
                trans: add(from.trans, scale(sub(to.trans, from.trans), f)),
            };
            let next = self.arm.ik_nearest(&p, &q).ok_or_else(|| {
                format!(
                    "no inverse kinematics within the joint limits at {:?}",
                    p.trans
                )
            })?;
            if dt > 0.0 {
                for i in 0..6 {
                    let w = (next[i] - q[i]).abs() / dt;
                    if w > self.arm.qd_max[i] {
                        return Err(format!(
                            "joint {} would need {w:.2} rad/s near {:?} (limit {:.2})",
                            i + 1,
                            p.trans,
                            self.arm.qd_max[i]
                        ));
                    }
                }
            }
            if joint_distance(&next, &q) > 1.0 {
                return Err(format!(
                    "the arm would flip configuration near {:?}",
                    p.trans
                ));
            }
            q = next;
        }
        Ok(())
    }
}
