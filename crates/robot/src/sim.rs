//! A UR controller at its 500 Hz cycle: `movel` (straight line, trapezoidal speed), `speedl`
//! (velocity with acceleration, stopping by itself after `t`), `stopl` (decelerate to rest), the
//! joint and TCP limits enforced, and a protective stop when a command would leave the workspace
//! or exceed a limit. Its state is what RTDE reports.

use serde::{Deserialize, Serialize};

use std::f64::consts::PI;

use crate::kinematics::{Arm, tool_down};
use crate::limits::Limits;
use crate::pose::{
    Pose, Transform, Vec3, add, dist, finite, mat_mul, mat_to_rotvec, norm, rotvec_to_mat, scale,
    sub, transpose,
};
use crate::script::Command;

/// The controller's cycle (s): 500 Hz.
pub const DT: f64 = 0.002;
/// `robot_mode` RUNNING.
pub const ROBOT_MODE_RUNNING: i32 = 7;
/// `safety_mode` NORMAL.
pub const SAFETY_MODE_NORMAL: i32 = 1;
/// `safety_mode` PROTECTIVE_STOP.
pub const SAFETY_MODE_PROTECTIVE_STOP: i32 = 3;
/// `runtime_state` STOPPED.
pub const RUNTIME_STOPPED: u32 = 1;
/// `runtime_state` PLAYING.
pub const RUNTIME_PLAYING: u32 = 2;

/// A ready pose: the arm in front of the base (along -y), elbow up, tool down.
pub const READY_Q: [f64; 6] = [1.33, -1.48, 1.97, -2.08, -PI / 2.0, 2.9];

/// What the RTDE interface reports each cycle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Seconds since the controller started.
    pub timestamp: f64,
    /// Joint positions (rad).
    pub actual_q: [f64; 6],
    /// Joint speeds (rad/s).
    pub actual_qd: [f64; 6],
    /// TCP pose `p[x,y,z,rx,ry,rz]`.
    #[serde(rename = "actual_TCP_pose")]
    pub actual_tcp_pose: [f64; 6],
    /// TCP speed (m/s, rad/s).
    #[serde(rename = "actual_TCP_speed")]
    pub actual_tcp_speed: [f64; 6],
    /// The joint target of this cycle (rad).
    pub target_q: [f64; 6],
    /// RUNNING is 7.
    pub robot_mode: i32,
    /// NORMAL is 1, PROTECTIVE_STOP is 3.
    pub safety_mode: i32,
    /// STOPPED is 1, PLAYING is 2.
    pub runtime_state: u32,
    /// The speed slider times any safety scaling (0..1).
    pub speed_scaling: f64,
}

impl RobotState {
    /// The TCP position (m).
    pub fn tcp(&self) -> Vec3 {
        [
            self.actual_tcp_pose[0],
            self.actual_tcp_pose[1],
            self.actual_tcp_pose[2],
        ]
    }
}

/// Why a command was refused or a protective stop raised.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The robot is in a protective stop; motion needs `unlock protective stop` first.
    #[error("protective stop ({0}): unlock it before moving")]
    Stopped(String),
    /// The command or its motion was stopped by a limit.
    #[error("protective stop: {0}")]
    Limit(String),
}

// one Motion per simulator: its size does not matter
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
enum Motion {
    Idle,
    Line {
        start: Transform,
        goal: Transform,
        /// The rotation from start to goal, as a rotation vector in the start's frame.
        turn: Vec3,
        /// Path length: metres, or radians for a pure rotation.
        length: f64,
        profile: Trapezoid,
        elapsed: f64,
    },
    Speed {
        target: [f64; 6],
        a: f64,
        remaining: f64,
    },
    Stop {
        a: f64,
    },
}

/// A trapezoidal speed profile over a straight line: from speed `v0` up to (at most) `v` with
/// acceleration `a`, then down to rest at the end. When even braking at once would overshoot,
/// it brakes harder, just enough.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trapezoid {
    length: f64,
    a: f64,
    v0: f64,
    /// Peak speed.
    vp: f64,
    /// End of the speed-up, start of the brake, end (s).
    t1: f64,
    t2: f64,
    total: f64,
    /// The brake's deceleration.
    brake: f64,
}

impl Trapezoid {
    /// The profile over `length` starting at speed `v0`.
    pub fn new(length: f64, a: f64, v: f64, v0: f64) -> Trapezoid {
        let v0 = v0.clamp(0.0, v);
        if length <= 0.0 {
            return Trapezoid {
                length: 0.0,
                a,
                v0: 0.0,
                vp: 0.0,
                t1: 0.0,
                t2: 0.0,
                total: 0.0,
                brake: a,
            };
        }
        if v0 * v0 / (2.0 * a) >= length {
            // brake at once
            let brake = v0 * v0 / (2.0 * length);
            let total = v0 / brake;
            return Trapezoid {
                length,
                a,
                v0,
                vp: v0,
                t1: 0.0,
                t2: 0.0,
                total,
                brake,
            };
        }
        let vp = v.min(((2.0 * a * length + v0 * v0) / 2.0).sqrt());
        let t1 = (vp - v0) / a;
        let d1 = (vp * vp - v0 * v0) / (2.0 * a);
        let d3 = vp * vp / (2.0 * a);
        let t2 = t1 + (length - d1 - d3).max(0.0) / vp;
        Trapezoid {
            length,
            a,
            v0,
            vp,
            t1,
            t2,
            total: t2 + vp / a,
            brake: a,
        }
    }

    /// Its duration (s).
    pub fn duration(&self) -> f64 {
        self.total
    }

    /// Distance covered after `t` seconds.
    pub fn s(&self, t: f64) -> f64 {
        if t >= self.total {
            return self.length;
        }
        if t < self.t1 {
            self.v0 * t + 0.5 * self.a * t * t
        } else if t < self.t2 {
            let d1 = self.v0 * self.t1 + 0.5 * self.a * self.t1 * self.t1;
            d1 + self.vp * (t - self.t1)
        } else {
            let r = self.total - t;
            self.length - 0.5 * self.brake * r * r
        }
    }
}

/// The simulated controller.
#[derive(Clone, Debug)]
pub struct Simulator {
    arm: Arm,
    limits: Limits,
    q: [f64; 6],
    qd: [f64; 6],
    /// TCP velocity (linear, angular) of the last cycle.
    xd: [f64; 6],
    time: f64,
    motion: Motion,
    safety_mode: i32,
    runtime_state: u32,
    stop_reason: Option<String>,
}

impl Simulator {
    /// A controller at rest at joints `q`; fails when `q` is outside the joint limits or its TCP
    /// outside the workspace.
    pub fn new(arm: Arm, limits: Limits, q: [f64; 6]) -> Result<Simulator, SimError> {
        if !arm.within_limits(&q) {
            return Err(SimError::Limit(format!(
                "start joints {q:?} outside the joint limits"
            )));
        }
        let tcp = arm.fk(&q).trans;
        if !limits.workspace.contains(tcp) {
            return Err(SimError::Limit(format!(
                "start TCP {tcp:?} outside the workspace"
            )));
        }
        Ok(Simulator {
            arm,
            limits,
            q,
            qd: [0.0; 6],
            xd: [0.0; 6],
            time: 0.0,
            motion: Motion::Idle,
            safety_mode: SAFETY_MODE_NORMAL,
            runtime_state: RUNTIME_STOPPED,
            stop_reason: None,
        })
    }

    /// A controller at rest with its TCP at `tcp`, tool pointing down, in the elbow-up
    /// configuration nearest [`READY_Q`].
    pub fn at_tcp(arm: Arm, limits: Limits, tcp: Vec3) -> Result<Simulator, SimError> {
        let goal = Transform {
            rot: tool_down(),
            trans: tcp,
        };
        let q = arm.ik_nearest(&goal, &READY_Q).ok_or_else(|| {
            SimError::Limit(format!("start TCP {tcp:?} has no inverse kinematics"))
        })?;
        Simulator::new(arm, limits, q)
    }

    /// The arm.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Seconds simulated.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The flange transform now.
    pub fn tcp(&self) -> Transform {
        self.arm.fk(&self.q)
    }

    /// True when no motion is under way.
    pub fn at_rest(&self) -> bool {
        matches!(self.motion, Motion::Idle)
    }

    /// Why the robot is in a protective stop, if it is.
    pub fn protective_stop(&self) -> Option<&str> {
        self.stop_reason.as_deref()
    }

    /// The state RTDE reports.
    pub fn state(&self) -> RobotState {
        let pose = Pose::from_transform(&self.tcp()).to_array();
        RobotState {
            timestamp: self.time,
            actual_q: self.q,
            actual_qd: self.qd,
            actual_tcp_pose: pose,
            actual_tcp_speed: self.xd,
            target_q: self.q,
            robot_mode: ROBOT_MODE_RUNNING,
            safety_mode: self.safety_mode,
            runtime_state: self.runtime_state,
            speed_scaling: 1.0,
        }
    }

    fn raise(&mut self, reason: String) -> SimError {
        tracing::warn!("simulator: protective stop: {reason}");
        self.motion = Motion::Idle;
        self.qd = [0.0; 6];
        self.xd = [0.0; 6];
        self.safety_mode = SAFETY_MODE_PROTECTIVE_STOP;
        self.runtime_state = RUNTIME_STOPPED;
        self.stop_reason = Some(reason.clone());
        SimError::Limit(reason)
    }

    /// Clears a protective stop (the Dashboard's `unlock protective stop`).
    pub fn unlock(&mut self) {
        self.safety_mode = SAFETY_MODE_NORMAL;
        self.stop_reason = None;
    }

    /// The Dashboard's `stop`: decelerate at the TCP limit and leave the program stopped.
    pub fn halt(&mut self) {
        if !self.at_rest() {
            self.motion = Motion::Stop {
                a: self.limits.max_tcp_accel,
            };
        }
        self.runtime_state = RUNTIME_STOPPED;
    }

    /// Starts executing `cmd`; a command that would leave the workspace or exceed a limit raises
    /// a protective stop (and is returned as the error).
    pub fn command(&mut self, cmd: &Command) -> Result<(), SimError> {
        if let Some(r) = &self.stop_reason {
            return Err(SimError::Stopped(r.clone()));
        }
        let lim = self.limits;
        let accel = |a: f64| -> Result<(), String> {
            if a > lim.max_tcp_accel * (1.0 + 1e-9) {
                Err(format!(
                    "acceleration {a} m/s^2 over the limit {}",
                    lim.max_tcp_accel
                ))
            } else {
                Ok(())
            }
        };
        let checked = match *cmd {
            Command::MoveL { pose, a, v } => accel(a)
                .and_then(|_| {
                    if v > lim.max_tcp_speed * (1.0 + 1e-9) {
                        return Err(format!(
                            "speed {v} m/s over the limit {}",
                            lim.max_tcp_speed
                        ));
                    }
                    if !finite(&pose.to_array()) || !lim.workspace.contains(pose.pos) {
                        return Err(format!("movel target {:?} outside the workspace", pose.pos));
                    }
                    let goal = pose.transform();
                    if self.arm.ik_nearest(&goal, &self.q).is_none() {
                        return Err(format!(
                            "movel target {:?} has no inverse kinematics within the joint limits",
                            pose.pos
                        ));
                    }
                    Ok(())
                })
                .map(|_| {
                    let start = self.tcp();
                    let goal = pose.transform();
                    let turn = mat_to_rotvec(&mat_mul(&transpose(&start.rot), &goal.rot));
                    let d = dist(start.trans, goal.trans);
                    let length = if d > 1e-9 { d } else { norm(turn) };
                    // issued while moving: the current speed along the new line carries on
                    // (the part across it is dropped)
                    let v0 = if d > 1e-9 {
                        let dir = scale(sub(goal.trans, start.trans), 1.0 / d);
                        self.xd[0] * dir[0] + self.xd[1] * dir[1] + self.xd[2] * dir[2]
                    } else {
                        0.0
                    };
                    Motion::Line {
                        start,
                        goal,
                        turn,
                        length,
                        profile: Trapezoid::new(length, a, v, v0),
                        elapsed: 0.0,
                    }
                }),
            Command::SpeedL { xd, a, t } => accel(a).and_then(|_| {
                let v = norm([xd[0], xd[1], xd[2]]);
                if !finite(&xd) || v > lim.max_tcp_speed * (1.0 + 1e-9) {
                    Err(format!(
                        "speedl speed {v} m/s over the limit {}",
                        lim.max_tcp_speed
                    ))
                } else {
                    Ok(Motion::Speed {
                        target: xd,
                        a,
                        remaining: t,
                    })
                }
            }),
            Command::StopL { a } => accel(a).map(|_| Motion::Stop { a }),
        };
        match checked {
            Ok(m) => {
                self.motion = m;
                self.runtime_state = RUNTIME_PLAYING;
                Ok(())
            }
            Err(reason) => Err(self.raise(reason)),
        }
    }

    /// One 2 ms cycle. A step that would leave the workspace, exceed a joint position or speed
    /// limit or the TCP speed raises a protective stop.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.time += DT;
        let now = self.tcp();
        let next = match &mut self.motion {
            Motion::Idle => {
                self.qd = [0.0; 6];
                self.xd = [0.0; 6];
                return Ok(());
            }
            Motion::Line {
                start,
                goal,
                turn,
                length,
                profile,
                elapsed,
            } => {
                *elapsed += DT;
                let s = profile.s(*elapsed);
                let f = if *length > 0.0 { s / *length } else { 1.0 };
                let next = Transform {
                    rot: mat_mul(&start.rot, &rotvec_to_mat(scale(*turn, f))),
                    trans: add(start.trans, scale(sub(goal.trans, start.trans), f)),
                };
                if *elapsed >= profile.duration() {
                    self.motion = Motion::Idle;
                }
                next
            }
            Motion::Speed {
                target,
                a,
                remaining,
            } => {
                let goal = if *remaining > 0.0 { *target } else { [0.0; 6] };
                *remaining -= DT;
                let xd = approach(self.xd, goal, *a * DT);
                if *remaining <= 0.0 && xd == [0.0; 6] {
                    self.motion = Motion::Idle;
                }
                integrate(&now, xd)
            }
            Motion::Stop { a } => {
                let xd = approach(self.xd, [0.0; 6], *a * DT);
                if xd == [0.0; 6] {
                    self.motion = Motion::Idle;
                }
                integrate(&now, xd)
            }
        };
        self.move_to(&now, &next)
    }

    fn move_to(&mut self, now: &Transform, next: &Transform) -> Result<(), SimError> {
        if !self.limits.workspace.contains(next.trans) {
            return Err(self.raise(format!("TCP would leave the workspace at {:?}", next.trans)));
        }
        let Some(q) = self.arm.ik_nearest(next, &self.q) else {
            return Err(self.raise(format!(
                "no inverse kinematics within the joint limits at {:?}",
                next.trans
            )));
        };
        let qd: Vec<f64> = q.iter().zip(&self.q).map(|(a, b)| (a - b) / DT).collect();
        if let Some(i) = (0..6).find(|&i| qd[i].abs() > self.arm.qd_max[i] * (1.0 + 1e-6)) {
            return Err(self.raise(format!(
                "joint {} speed {:.3} rad/s over its limit {:.3} (near a singularity?)",
                i + 1,
                qd[i],
                self.arm.qd_max[i]
            )));
        }
        let lin = scale(sub(next.trans, now.trans), 1.0 / DT);
        if norm(lin) > self.limits.max_tcp_speed * (1.0 + 1e-6) {
            return Err(self.raise(format!("TCP speed {:.3} m/s over the limit", norm(lin))));
        }
        let ang = scale(
            mat_to_rotvec(&mat_mul(&next.rot, &transpose(&now.rot))),
            1.0 / DT,
        );
        self.qd = std::array::from_fn(|i| qd[i]);
        self.q = q;
        self.xd = [lin[0], lin[1], lin[2], ang[0], ang[1], ang[2]];
        if self.at_rest() {
            self.runtime_state = RUNTIME_STOPPED;
        }
        Ok(())
    }

    /// Runs cycles until at rest or `max_s` simulated seconds have passed.
    pub fn run_until_rest(&mut self, max_s: f64) -> Result<(), SimError> {
        let end = self.time + max_s;
        while !self.at_rest() && self.time < end {
            self.step()?;
        }
        Ok(())
    }
}

/// Moves the velocity `from` toward `to` by at most `dv` in linear norm (the angular part scaled
/// by the same fraction of its own gap).
fn approach(from: [f64; 6], to: [f64; 6], dv: f64) -> [f64; 6] {
    let gap = norm([to[0] - from[0], to[1] - from[1], to[2] - from[2]]);
    let rot_gap = norm([to[3] - from[3], to[4] - from[4], to[5] - from[5]]);
    let f = if gap <= dv && rot_gap <= dv {
        1.0
    } else {
        (dv / gap.max(rot_gap)).min(1.0)
    };
    if f >= 1.0 {
        return to;
    }
    std::array::from_fn(|i| from[i] + (to[i] - from[i]) * f)
}

/// The pose after one cycle at velocity `xd` (angular velocity in the base frame).
fn integrate(now: &Transform, xd: [f64; 6]) -> Transform {
    Transform {
        rot: mat_mul(
            &rotvec_to_mat([xd[3] * DT, xd[4] * DT, xd[5] * DT]),
            &now.rot,
        ),
        trans: add(now.trans, [xd[0] * DT, xd[1] * DT, xd[2] * DT]),
    }
}
