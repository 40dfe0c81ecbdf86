//! The library side of `egopat3d robot state | fake | run`: option structs and one function each,
//! so the binary wires its subcommands in a few lines.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::behaviour::{Behaviour, BehaviourConfig, Prediction, Setting};
use crate::calibration::{CalibrationError, CameraToBase, HeadPoses};
use crate::fake::{FakeController, FakeError, FakeOptions};
use crate::guards::Guards;
use crate::kinematics::Arm;
use crate::limits::Limits;
use crate::pose::{Transform, norm};
use crate::rtde::client::{RtdeClient, RtdeError, STATE_VARIABLES};
use crate::separation::Separation;
use crate::sim::{RobotState, SAFETY_MODE_PROTECTIVE_STOP, SimError, Simulator};
use crate::wire::{ScriptSender, WireError};

/// Everything the robot commands can fail with.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// RTDE.
    #[error(transparent)]
    Rtde(#[from] RtdeError),
    /// URScript or Dashboard socket.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// Calibration or head-pose file.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The fake controller.
    #[error(transparent)]
    Fake(#[from] FakeError),
    /// The simulator (measuring the separation distance).
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A predictions file.
    #[error("{path}: {message}")]
    Predictions {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line.
        message: String,
    },
    /// The control loop's thread died.
    #[error("the robot control loop ended abnormally")]
    ControlLoop,
    /// The robot reported a protective stop; the run stopped sending.
    #[error("the robot reports a protective stop (safety_mode 3); nothing more was sent")]
    ProtectiveStop,
}

/// `robot state`.
#[derive(Clone, Debug)]
pub struct StateOptions {
    /// The controller.
    pub host: String,
    /// Its RTDE port (30004).
    pub rtde_port: u16,
    /// Socket timeout.
    pub timeout: Duration,
}

impl StateOptions {
    /// Port 30004, 2 s timeout.
    pub fn new(host: &str) -> StateOptions {
        StateOptions {
            host: host.into(),
            rtde_port: 30004,
            timeout: Duration::from_secs(2),
        }
    }
}

/// Reads one state over RTDE.
pub fn state(opts: &StateOptions) -> Result<RobotState, RobotError> {
    let mut c = RtdeClient::connect(&opts.host, opts.rtde_port, opts.timeout)?;
    c.setup_outputs(&STATE_VARIABLES, 125.0)?;
    c.start()?;
    let s = c.receive_state()?;
    c.pause()?;
    Ok(s)
}

/// The JSON object `robot state --json` prints.
pub fn state_json(s: &RobotState) -> serde_json::Value {
    serde_json::json!({
        "actual_q": s.actual_q,
        "actual_TCP_pose": s.actual_tcp_pose,
        "robot_mode": s.robot_mode,
        "safety_mode": s.safety_mode,
    })
}

/// `robot fake`: starts the fake controller (the caller keeps it alive, see
/// [`FakeController::wait`]).
pub fn fake(opts: FakeOptions) -> Result<FakeController, RobotError> {
    Ok(FakeController::start(opts)?)
}

/// `robot run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// avoid or reach.
    pub setting: Setting,
    /// The controller.
    pub host: String,
    /// RTDE port (30004).
    pub rtde_port: u16,
    /// URScript port (30002 secondary, 30003 real-time).
    pub script_port: u16,
    /// Camera (or head reference) to base; None: predictions are already in the base frame.
    pub calibration: Option<PathBuf>,
    /// Head poses (JSON lines), when the camera moves with the head.
    pub head_poses: Option<PathBuf>,
    /// The behaviours; `radius` is replaced by the ISO/TS 15066 distance unless `radius` below is set.
    pub behaviour: BehaviourConfig,
    /// A fixed ball radius (m) instead of the separation distance.
    pub radius: Option<f64>,
    /// The measured prediction latency (s), for the separation distance.
    pub latency_s: f64,
    /// The arm.
    pub arm: Arm,
    /// The limits the guards hold.
    pub limits: Limits,
    /// Replay predictions at their timestamps (a file) rather than as they come (a live stream).
    pub pace: bool,
    /// Socket timeout.
    pub timeout: Duration,
}

impl RunOptions {
    /// Defaults for `setting` on `host`.
    pub fn new(setting: Setting, host: &str) -> RunOptions {
        RunOptions {
            setting,
            host: host.into(),
            rtde_port: 30004,
            script_port: 30002,
            calibration: None,
            head_poses: None,
            behaviour: BehaviourConfig::default(),
            radius: None,
            latency_s: 0.1,
            arm: Arm::ur10e(),
            limits: Limits::default(),
            pace: true,
            timeout: Duration::from_secs(2),
        }
    }

    /// The separation distance at these settings (stopping measured on the simulator).
    pub fn separation(&self) -> Result<Separation, RobotError> {
        let sim = Simulator::at_tcp(self.arm, self.limits, FakeOptions::default().start_tcp)?;
        Ok(Separation::measure(
            sim,
            self.behaviour.speed,
            self.behaviour.accel,
            self.latency_s,
        )?)
    }
}

/// What a run did.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunSummary {
    /// The ball's radius used (m).
    pub radius_m: f64,
    /// Predictions taken.
    pub predictions: usize,
    /// Predictions dropped (no head pose, invalid).
    pub dropped: usize,
    /// URScript lines sent.
    pub commands: usize,
}

/// Reads a predictions file: JSON lines `{"t": s, "target": [x, y, z], "confidence": c}`.
pub fn read_predictions(path: &Path) -> Result<Vec<Prediction>, RobotError> {
    let bad = |message: String| RobotError::Predictions {
        path: path.into(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(no, l)| serde_json::from_str(l).map_err(|e| bad(format!("line {}: {e}", no + 1))))
        .collect()
}

/// Runs `opts.setting` against the controller with `predictions` (camera frame) until the
/// stream has ended and the arm is at rest.
pub fn run(
    opts: &RunOptions,
    predictions: impl Iterator<Item = Prediction>,
) -> Result<RunSummary, RobotError> {
    run_observed(opts, predictions, |_, _| {})
}

/// [`run`], calling `observe` with each state the controller reports (at 125 Hz) and the
/// ball's radius (m), as a live view needs.
pub fn run_observed(
    opts: &RunOptions,
    predictions: impl Iterator<Item = Prediction>,
    mut observe: impl FnMut(&RobotState, f64) + Send + 'static,
) -> Result<RunSummary, RobotError> {
    let to_base = CameraToBase {
        calibration: match &opts.calibration {
            Some(p) => crate::calibration::load(p)?,
            None => {
                tracing::warn!(
                    "robot run: no calibration: predictions are taken as base-frame points"
                );
                Transform::IDENTITY
            }
        },
        head: opts
            .head_poses
            .as_deref()
            .map(HeadPoses::load)
            .transpose()?,
    };
    let mut cfg = opts.behaviour;
    cfg.radius = match opts.radius {
        Some(r) => r,
        None => {
            let s = opts.separation()?;
            tracing::info!("separation distance: {s}");
            s.distance()
        }
    };
    let mut summary = RunSummary {
        radius_m: cfg.radius,
        ..RunSummary::default()
    };
    let mut rtde = RtdeClient::connect(&opts.host, opts.rtde_port, opts.timeout)?;
    rtde.setup_outputs(&STATE_VARIABLES, 125.0)?;
    rtde.start()?;
    let mut script = ScriptSender::connect(&opts.host, opts.script_port, opts.timeout)?;
    let mut behaviour = Behaviour::new(
        opts.setting,
        cfg,
        Guards {
            arm: opts.arm,
            limits: opts.limits,
        },
    );

    let (tx, rx) = mpsc::channel::<Prediction>();
    let clock = Instant::now();
    // the control loop on its own thread; the predictions (which need not be Send: a live
    // predictor) are pulled on the caller's
    let control = std::thread::spawn(move || {
        let mut ended = false;
        let result = loop {
            let state = match rtde.receive_state() {
                Ok(s) => s,
                Err(e) => {
                    tracing::error!("robot run: {e}");
                    if let Err(e) = rtde.reconnect() {
                        break Err(e.into());
                    }
                    continue;
                }
            };
            observe(&state, summary.radius_m);
            let now = clock.elapsed().as_secs_f64();
            loop {
                match rx.try_recv() {
                    Ok(p) => match to_base.map(p.t, p.target) {
                        Some(target) => {
                            summary.predictions += 1;
                            behaviour.on_prediction(now, Prediction { target, ..p });
                        }
                        None => {
                            summary.dropped += 1;
                            tracing::warn!(
                                "robot run: no head pose at t = {}: prediction dropped",
                                p.t
                            );
                        }
                    },
                    Err(mpsc::TryRecvError::Empty) => break,
                    Err(mpsc::TryRecvError::Disconnected) => {
                        ended = true;
                        behaviour.on_end();
                        break;
                    }
                }
            }
            if state.safety_mode == SAFETY_MODE_PROTECTIVE_STOP {
                tracing::error!("robot run: protective stop reported; stopping");
                break Err(RobotError::ProtectiveStop);
            }
            if let Some(cmd) = behaviour.tick(now, &state) {
                if let Err(e) = script.send(&cmd) {
                    break Err(e.into());
                }
                summary.commands += 1;
            }
            let speed = norm([
                state.actual_tcp_speed[0],
                state.actual_tcp_speed[1],
                state.actual_tcp_speed[2],
            ]);
            if ended && speed < 1e-6 && !behaviour.retreating() {
                break Ok(());
            }
        };
        result.map(|_| summary)
    });
    let start = Instant::now();
    let mut first = None;
    for p in predictions {
        if opts.pace {
            let t0 = *first.get_or_insert(p.t);
            let due = start + Duration::from_secs_f64((p.t - t0).max(0.0));
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        // the control loop has ended (an error): stop feeding
        if tx.send(p).is_err() {
            break;
        }
    }
    drop(tx);
    control.join().unwrap_or(Err(RobotError::ControlLoop))
}
