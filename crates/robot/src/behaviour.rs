//! The two settings of the paper as control loops over the newest prediction (robot base
//! frame): avoid (retreat while the predicted target is within r of the TCP, `speedl` re-sent
//! each cycle with a short t) and reach (`movel` to the target plus an approach offset,
//! re-targeted when the prediction moves). Every command passes the guards; a watchdog sends
//! `stopl` when the newest prediction is stale or the stream has ended.

use serde::{Deserialize, Serialize};

use crate::guards::Guards;
use crate::pose::{Pose, Vec3, add, dist, finite, norm, scale, sub};
use crate::script::Command;
use crate::sim::{RobotState, SAFETY_MODE_PROTECTIVE_STOP};

/// A predicted action target: when, where (metres), how confident (0..1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Seconds (the stream's clock).
    pub t: f64,
    /// The 3D target.
    pub target: Vec3,
    /// Confidence in [0, 1].
    pub confidence: f64,
}

/// Which setting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Setting {
    /// Setting 1: move away from the predicted target.
    Avoid,
    /// Setting 2: reach the predicted target.
    Reach,
}

/// The behaviours' parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BehaviourConfig {
    /// Tool speed of every motion (m/s).
    pub speed: f64,
    /// Tool acceleration of every motion and of `stopl` (m/s^2).
    pub accel: f64,
    /// The avoid ball's radius r (m).
    pub radius: f64,
    /// The prediction's error bound (m): avoid treats a predicted target within r plus this as
    /// inside the ball, so that the true target is outside r when the retreat ends.
    #[serde(default)]
    pub uncertainty: f64,
    /// The avoid retreat ends beyond r plus the uncertainty plus this (m).
    pub hysteresis: f64,
    /// The `t` of each `speedl` (s): a lost link stops the arm after it.
    pub speedl_t: f64,
    /// Reach goes to the target plus this offset (m).
    pub approach_offset: Vec3,
    /// Reach re-targets when the goal moves more than this (m).
    pub retarget: f64,
    /// Reach ignores predictions below this confidence.
    pub min_confidence: f64,
    /// The watchdog stops the robot when the newest prediction is older than this (s).
    pub stale_s: f64,
}

impl Default for BehaviourConfig {
    /// 0.5 m/s, 1.5 m/s^2, r = 0.8 m (see [`crate::separation`] for the measured value), no
    /// uncertainty, 5 cm hysteresis, 0.1 s speedl, no approach offset, 2 cm re-target, confidence 0.5, 200 ms.
    fn default() -> BehaviourConfig {
        BehaviourConfig {
            speed: 0.5,
            accel: 1.5,
            radius: 0.8,
            uncertainty: 0.0,
            hysteresis: 0.05,
            speedl_t: 0.1,
            approach_offset: [0.0; 3],
            retarget: 0.02,
            min_confidence: 0.5,
            stale_s: 0.2,
        }
    }
}

/// One behaviour with its guards and watchdog.
pub struct Behaviour {
    setting: Setting,
    cfg: BehaviourConfig,
    guards: Guards,
    /// The newest valid prediction and the time it arrived.
    newest: Option<(f64, Prediction)>,
    ended: bool,
    /// Motion commanded since the last stop.
    moving: bool,
    retreating: bool,
    goal: Option<Vec3>,
    reported_stop: bool,
    /// The last guard refusal logged.
    last_refusal: Option<String>,
}

impl Behaviour {
    /// A behaviour of `setting`.
    pub fn new(setting: Setting, cfg: BehaviourConfig, guards: Guards) -> Behaviour {
        Behaviour {
            setting,
            cfg,
            guards,
            newest: None,
            ended: false,
            moving: false,
            retreating: false,
            goal: None,
            reported_stop: false,
            last_refusal: None,
        }
    }

    /// Takes a prediction that arrived at `now`; NaN or out-of-range ones are logged and dropped.
    pub fn on_prediction(&mut self, now: f64, p: Prediction) {
        if !finite(&p.target) || !p.t.is_finite() || !(0.0..=1.0).contains(&p.confidence) {
            tracing::warn!("behaviour: dropped an invalid prediction {p:?}");
            return;
        }
        self.newest = Some((now, p));
    }

    /// The prediction stream has ended.
    pub fn on_end(&mut self) {
        self.ended = true;
    }

    /// True while a retreat is under way (avoid).
    pub fn retreating(&self) -> bool {
        self.retreating
    }

    fn stop(&mut self, why: &str) -> Option<Command> {
        self.retreating = false;
        self.goal = None;
        if !self.moving {
            return None;
        }
        tracing::info!("behaviour: stopl ({why})");
        self.moving = false;
        Some(Command::StopL { a: self.cfg.accel })
    }

    /// One control cycle at `now` with the robot in `state`: the command to send, if any (it has
    /// passed the guards).
    pub fn tick(&mut self, now: f64, state: &RobotState) -> Option<Command> {
        if state.safety_mode == SAFETY_MODE_PROTECTIVE_STOP {
            if !self.reported_stop {
                tracing::error!("behaviour: the robot reports a protective stop; sending nothing");
                self.reported_stop = true;
            }
            self.moving = false;
            self.goal = None;
            return None;
        }
        self.reported_stop = false;
        let Some((arrived, p)) = self.newest else {
            return if self.ended {
                self.stop("the stream ended")
            } else {
                None
            };
        };
        if self.ended {
            return self.stop("the stream ended");
        }
        if now - arrived > self.cfg.stale_s {
            return self.stop("the newest prediction is stale");
        }
        let cmd = match self.setting {
            Setting::Avoid => self.avoid(state, p.target)?,
            Setting::Reach => self.reach(state, &p)?,
        };
        match self.guards.check(&cmd, state) {
            Ok(()) => {
                self.last_refusal = None;
                self.moving = !matches!(cmd, Command::StopL { .. });
                Some(cmd)
            }
            Err(e) => {
                // logged once per reason, not every cycle
                if self.last_refusal.as_ref() != Some(&e.reason) {
                    tracing::warn!("behaviour: {e}");
                    self.last_refusal = Some(e.reason.clone());
                }
                // a refused reach goal is not retried until the prediction moves
                let refused = self.goal;
                let stop = self.stop("a guard held the command back");
                self.goal = refused;
                stop
            }
        }
    }

    fn avoid(&mut self, state: &RobotState, target: Vec3) -> Option<Command> {
        let tcp = state.tcp();
        let d = dist(tcp, target);
        let ball = self.cfg.radius + self.cfg.uncertainty;
        if !self.retreating && d < ball {
            tracing::info!(
                "avoid: target {d:.3} m from the TCP, inside r = {:.3} plus the prediction's \
                 uncertainty {:.3}: retreating",
                self.cfg.radius,
                self.cfg.uncertainty
            );
            self.retreating = true;
        }
        if self.retreating && d > ball + self.cfg.hysteresis {
            return self.stop("outside the ball");
        }
        if !self.retreating {
            return None;
        }
        let away = if d > 1e-6 {
            scale(sub(tcp, target), 1.0 / d)
        } else {
            [0.0, 0.0, 1.0]
        };
        let mut v = scale(away, self.cfg.speed);
        // slide along the workspace box: drop the components that would leave it before the arm
        // can stop
        let ws = &self.guards.limits.workspace;
        let margin = self.cfg.speed * self.cfg.speedl_t
            + self.cfg.speed * self.cfg.speed / (2.0 * self.cfg.accel)
            + 1e-3;
        for i in 0..3 {
            if (v[i] > 0.0 && tcp[i] + margin > ws.max[i])
                || (v[i] < 0.0 && tcp[i] - margin < ws.min[i])
            {
                v[i] = 0.0;
            }
        }
        if norm(v) < 1e-3 {
            return self.stop("cornered against the workspace box");
        }
        let v = scale(v, self.cfg.speed / norm(v));
        Some(Command::SpeedL {
            xd: [v[0], v[1], v[2], 0.0, 0.0, 0.0],
            a: self.cfg.accel,
            t: self.cfg.speedl_t,
        })
    }

    fn reach(&mut self, state: &RobotState, p: &Prediction) -> Option<Command> {
        if p.confidence < self.cfg.min_confidence {
            return None;
        }
        let goal = add(p.target, self.cfg.approach_offset);
        if self
            .goal
            .is_some_and(|g| dist(g, goal) <= self.cfg.retarget)
        {
            return None;
        }
        self.goal = Some(goal);
        let r = state.actual_tcp_pose;
        Some(Command::MoveL {
            pose: Pose {
                pos: goal,
                rotvec: [r[3], r[4], r[5]],
            },
            a: self.cfg.accel,
            v: self.cfg.speed,
        })
    }
}
