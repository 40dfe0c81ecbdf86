//! The protective separation distance of ISO/TS 15066 speed-and-separation monitoring,
//! S = S_h + S_r + S_s + C + Z_d + Z_r, with the stopping time and distance measured on the
//! simulator: the default radius of the avoid behaviour's ball.

use std::fmt;

use serde::Serialize;

use crate::limits::Limits;
use crate::pose::dist;
use crate::script::Command;
use crate::sim::{DT, SimError, Simulator};

/// The terms of the separation distance (metres, seconds, m/s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Separation {
    /// Human approach speed (ISO 13855: 1.6 m/s).
    pub human_speed: f64,
    /// The measured latency of the prediction (s).
    pub latency_s: f64,
    /// The robot's reaction time: from a prediction to the controller acting on it (s).
    pub reaction_s: f64,
    /// The robot's speed when it reacts (m/s).
    pub robot_speed: f64,
    /// Stopping time from that speed (s), from the simulator.
    pub stopping_time_s: f64,
    /// Stopping distance S_s (m), from the simulator.
    pub stopping_distance_m: f64,
    /// Intrusion distance C (m).
    pub intrusion_m: f64,
    /// Position uncertainty of the human Z_d (m).
    pub human_uncertainty_m: f64,
    /// Position uncertainty of the robot Z_r (m).
    pub robot_uncertainty_m: f64,
}

impl Separation {
    /// S_h: the human's travel over latency, reaction and stopping time.
    pub fn human_travel(&self) -> f64 {
        self.human_speed * (self.latency_s + self.reaction_s + self.stopping_time_s)
    }

    /// S_r: the robot's travel during its reaction time.
    pub fn robot_travel(&self) -> f64 {
        self.robot_speed * self.reaction_s
    }

    /// S, the protective separation distance (m).
    pub fn distance(&self) -> f64 {
        self.human_travel()
            + self.robot_travel()
            + self.stopping_distance_m
            + self.intrusion_m
            + self.human_uncertainty_m
            + self.robot_uncertainty_m
    }

    /// The terms with the stopping time and distance measured by running the simulator at
    /// `speed` along +x from `sim`'s pose and sending `stopl(accel)`.
    pub fn measure(
        mut sim: Simulator,
        speed: f64,
        accel: f64,
        latency_s: f64,
    ) -> Result<Separation, SimError> {
        let lim: Limits = *sim.limits();
        sim.command(&Command::SpeedL {
            xd: [speed, 0.0, 0.0, 0.0, 0.0, 0.0],
            a: lim.max_tcp_accel,
            t: 10.0,
        })?;
        while sim.state().actual_tcp_speed[0] < speed - 1e-9 {
            sim.step()?;
        }
        let (t0, p0) = (sim.time(), sim.tcp().trans);
        sim.command(&Command::StopL { a: accel })?;
        sim.run_until_rest(60.0)?;
        Ok(Separation {
            human_speed: 1.6,
            latency_s,
            reaction_s: 0.02,
            robot_speed: speed,
            // the last cycle only confirms rest
            stopping_time_s: sim.time() - t0 - DT,
            stopping_distance_m: dist(sim.tcp().trans, p0),
            intrusion_m: 0.0,
            human_uncertainty_m: 0.05,
            robot_uncertainty_m: 0.001,
        })
    }
}

impl fmt::Display for Separation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "r = {:.3} m (ISO/TS 15066: S_h {:.3} = {} m/s x ({} s latency + {} s reaction + {:.3} s stopping), \
             S_r {:.3}, S_s {:.3}, C {:.3}, Z_d {:.3}, Z_r {:.3})",
            self.distance(),
            self.human_travel(),
            self.human_speed,
            self.latency_s,
            self.reaction_s,
            self.stopping_time_s,
            self.robot_travel(),
            self.stopping_distance_m,
            self.intrusion_m,
            self.human_uncertainty_m,
            self.robot_uncertainty_m
        )
    }
}
