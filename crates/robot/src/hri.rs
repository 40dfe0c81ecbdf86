//! The HRI evaluation of both settings on the simulated UR10e: per clip, the predicted targets
//! over time, the hand's true path and the true target; the robot placed so that its TCP starts
//! within r of the true target; avoid and reach run in the simulator at 500 Hz with the
//! behaviours at 125 Hz; the metrics of `demo --hri` and a picture per setting.

use std::path::Path;

use serde::Serialize;

use crate::behaviour::{Behaviour, BehaviourConfig, Prediction, Setting};
use crate::guards::Guards;
use crate::kinematics::Arm;
use crate::limits::Limits;
use crate::pose::{Vec3, add, dist, sub};
use crate::sim::{DT, Simulator};

/// One clip: everything in one frame (any), times in seconds.
#[derive(Clone, Debug)]
pub struct Clip {
    /// The predictions in the order they became available.
    pub predictions: Vec<Prediction>,
    /// The hand's true path: (t, position).
    pub hand: Vec<(f64, Vec3)>,
    /// The true action target.
    pub target: Vec3,
}

/// How the harness places the robot and judges arrival.
#[derive(Clone, Copy, Debug)]
pub struct HriOptions {
    /// The arm.
    pub arm: Arm,
    /// Its limits.
    pub limits: Limits,
    /// The behaviours (the ball's radius r included).
    pub behaviour: BehaviourConfig,
    /// Where each clip's true target is put in the base frame (the clip is translated).
    pub placement: Vec3,
    /// The TCP starts this fraction of r straight above the true target.
    pub start_fraction: f64,
    /// The hand has reached its target when its fingertip is within this of it (m): touching,
    /// to the landmark's precision.
    pub arrival_tolerance: f64,
    /// Behaviour cycles per second.
    pub control_hz: f64,
}

impl HriOptions {
    /// The UR10e with default limits and behaviours that accelerate and stop at the arm's TCP
    /// acceleration limit (the hardest retreat the guards allow, and so the shortest stopping
    /// distance in r), r the ISO/TS 15066 separation distance at `latency_s` of prediction
    /// latency (stopping measured on the simulator), targets at (0, -0.7, 0.1), the TCP r/2
    /// above, arrival within 1 cm, control at 125 Hz.
    pub fn new(latency_s: f64) -> Result<HriOptions, HriError> {
        let (arm, limits, mut behaviour) =
            (Arm::ur10e(), Limits::default(), BehaviourConfig::default());
        behaviour.accel = limits.max_tcp_accel;
        let placement = [0.0, -0.7, 0.1];
        let sim = Simulator::at_tcp(arm, limits, add(placement, [0.0, 0.0, 0.3]))
            .map_err(|e| HriError::Input(e.to_string()))?;
        let s = crate::separation::Separation::measure(
            sim,
            behaviour.speed,
            behaviour.accel,
            latency_s,
        )
        .map_err(|e| HriError::Input(format!("measuring the stopping distance: {e}")))?;
        tracing::info!("HRI: separation distance {s}");
        behaviour.radius = s.distance();
        Ok(HriOptions {
            arm,
            limits,
            behaviour,
            placement,
            start_fraction: 0.5,
            arrival_tolerance: 0.01,
            control_hz: 125.0,
        })
    }
}

/// Setting 1's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AvoidReport {
    /// "avoid".
    pub setting: &'static str,
    /// Clips run.
    pub clips: usize,
    /// Fraction of clips whose TCP was outside the ball when the hand reached its target.
    pub outside_ball_at_arrival: f64,
    /// Per clip: the closest the hand came to the TCP (m).
    pub closest_hand_tcp_m: Vec<f64>,
}

/// Setting 2's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReachReport {
    /// "reach".
    pub setting: &'static str,
    /// Clips run.
    pub clips: usize,
    /// Per clip: the TCP's distance to the true target (plus the approach offset) at rest after the stream (m).
    pub final_distance_m: Vec<f64>,
    /// Their median (m).
    pub median_final_distance_m: f64,
    /// The predictions' error at the 100% stage (the last prediction), mean over clips (cm).
    pub model_100_stage_cm: f64,
}

/// What one clip's run recorded, in the base frame.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// (t, TCP position) each control cycle.
    pub tcp: Vec<(f64, Vec3)>,
    /// The hand path, placed.
    pub hand: Vec<(f64, Vec3)>,
    /// The predictions, placed.
    pub predictions: Vec<Vec3>,
    /// The true target, placed.
    pub target: Vec3,
    /// The TCP at the start.
    pub start: Vec3,
    /// Protective stops raised.
    pub protective_stops: usize,
}

/// A clip or option the harness cannot run.
#[derive(Debug, thiserror::Error)]
pub enum HriError {
    /// Bad input, named.
    #[error("HRI harness: {0}")]
    Input(String),
    /// The picture could not be written.
    #[error("HRI harness: picture {path}: {message}")]
    Picture {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        message: String,
    },
}

/// The hand's position at `t` (linear between samples, held at the ends; `hand` not empty).
pub fn hand_at(hand: &[(f64, Vec3)], t: f64) -> Vec3 {
    let k = hand.partition_point(|(ht, _)| *ht <= t);
    if k == 0 {
        return hand[0].1;
    }
    if k == hand.len() {
        return hand[k - 1].1;
    }
    let ((t0, a), (t1, b)) = (hand[k - 1], hand[k]);
    let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    add(a, crate::pose::scale(sub(b, a), f))
}

/// The time the hand reaches the target: first within `tol`, else its closest approach.
fn arrival(hand: &[(f64, Vec3)], target: Vec3, tol: f64) -> f64 {
    hand.iter()
        .find(|(_, p)| dist(*p, target) <= tol)
        .or_else(|| {
            hand.iter()
                .min_by(|a, b| dist(a.1, target).total_cmp(&dist(b.1, target)))
        })
        .map_or(0.0, |h| h.0)
}

fn validate(k: usize, c: &Clip) -> Result<(), HriError> {
    let bad = |m: &str| Err(HriError::Input(format!("clip {k}: {m}")));
    if c.hand.is_empty() {
        return bad("no hand path");
    }
    if !crate::pose::finite(&c.target)
        || c.hand
            .iter()
            .any(|(t, p)| !t.is_finite() || !crate::pose::finite(p))
    {
        return bad("non-finite target or hand path");
    }
    if c.hand.windows(2).any(|w| w[1].0 < w[0].0)
        || c.predictions.windows(2).any(|w| w[1].t < w[0].t)
    {
        return bad("times out of order");
    }
    Ok(())
}

/// Runs one clip in one setting.
pub fn run_clip(clip: &Clip, setting: Setting, opts: &HriOptions) -> Result<Trace, HriError> {
    let shift = sub(opts.placement, clip.target);
    let place = |p: Vec3| add(p, shift);
    let r = opts.behaviour.radius;
    let start = add(opts.placement, [0.0, 0.0, opts.start_fraction * r]);
    let mut sim = Simulator::at_tcp(opts.arm, opts.limits, start)
        .map_err(|e| HriError::Input(format!("cannot place the TCP at {start:?}: {e}")))?;
    let guards = Guards {
        arm: opts.arm,
        limits: opts.limits,
    };
    let mut b = Behaviour::new(setting, opts.behaviour, guards);
    let t0 = clip.hand[0]
        .0
        .min(clip.predictions.first().map_or(f64::INFINITY, |p| p.t));
    let end = clip
        .hand
        .last()
        .map_or(t0, |h| h.0)
        .max(clip.predictions.last().map_or(t0, |p| p.t));
    let every = ((1.0 / opts.control_hz) / DT).round().max(1.0) as u64;
    let mut trace = Trace {
        hand: clip.hand.iter().map(|(t, p)| (*t, place(*p))).collect(),
        predictions: clip.predictions.iter().map(|p| place(p.target)).collect(),
        target: opts.placement,
        start,
        ..Trace::default()
    };
    let mut next_pred = 0;
    let mut cycle: u64 = 0;
    // after the stream: until the robot rests (at most 5 s)
    loop {
        let now = t0 + sim.time();
        while next_pred < clip.predictions.len() && clip.predictions[next_pred].t <= now {
            let p = clip.predictions[next_pred];
            b.on_prediction(
                now,
                Prediction {
                    target: place(p.target),
                    ..p
                },
            );
            next_pred += 1;
        }
        if now > end {
            b.on_end();
        }
        if cycle.is_multiple_of(every) {
            let state = sim.state();
            trace.tcp.push((now, state.tcp()));
            if let Some(cmd) = b.tick(now, &state)
                && sim.command(&cmd).is_err()
            {
                trace.protective_stops += 1;
            }
            if now > end && sim.at_rest() || now > end + 5.0 {
                break;
            }
        }
        if sim.step().is_err() {
            trace.protective_stops += 1;
        }
        cycle += 1;
    }
    Ok(trace)
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Runs every clip in both settings; returns the figures and the traces (avoid, reach).
pub fn evaluate(
    clips: &[Clip],
    opts: &HriOptions,
) -> Result<(AvoidReport, ReachReport, Vec<Trace>, Vec<Trace>), HriError> {
    if clips.is_empty() {
        return Err(HriError::Input("no clips".into()));
    }
    for (k, c) in clips.iter().enumerate() {
        validate(k, c)?;
    }
    let r = opts.behaviour.radius;
    let mut avoid = Vec::new();
    let mut reach = Vec::new();
    let (mut outside, mut closest, mut finals, mut last_err) =
        (0usize, Vec::new(), Vec::new(), 0.0);
    for c in clips {
        let a = run_clip(c, Setting::Avoid, opts)?;
        let ta = arrival(&a.hand, a.target, opts.arrival_tolerance);
        let tcp_at = |tr: &Trace, t: f64| {
            tr.tcp
                .iter()
                .min_by(|x, y| (x.0 - t).abs().total_cmp(&(y.0 - t).abs()))
                .map_or(tr.start, |s| s.1)
        };
        if dist(tcp_at(&a, ta), hand_at(&a.hand, ta)) > r {
            outside += 1;
        }
        closest.push(
            a.tcp
                .iter()
                .map(|(t, p)| dist(*p, hand_at(&a.hand, *t)))
                .fold(f64::INFINITY, f64::min),
        );
        let g = run_clip(c, Setting::Reach, opts)?;
        let goal = add(g.target, opts.behaviour.approach_offset);
        finals.push(g.tcp.last().map_or(f64::NAN, |s| dist(s.1, goal)));
        last_err += c
            .predictions
            .last()
            .map_or(f64::NAN, |p| dist(p.target, c.target));
        avoid.push(a);
        reach.push(g);
    }
    let n = clips.len();
    Ok((
        AvoidReport {
            setting: "avoid",
            clips: n,
            outside_ball_at_arrival: outside as f64 / n as f64,
            closest_hand_tcp_m: closest,
        },
        ReachReport {
            setting: "reach",
            clips: n,
            median_final_distance_m: median(&finals),
            final_distance_m: finals,
            model_100_stage_cm: 100.0 * last_err / n as f64,
        },
        avoid,
        reach,
    ))
}

/// Runs [`evaluate`] and writes `hri_avoid.png` and `hri_reach.png` into `dir`; the figures
/// and the avoid traces.
pub fn evaluate_and_draw(
    clips: &[Clip],
    opts: &HriOptions,
    dir: &Path,
) -> Result<(AvoidReport, ReachReport, Vec<Trace>), HriError> {
    let (a, r, ta, tr) = evaluate(clips, opts)?;
    crate::picture::draw(
        &dir.join("hri_avoid.png"),
        "setting 1: avoid",
        &ta,
        opts,
        true,
    )?;
    crate::picture::draw(
        &dir.join("hri_reach.png"),
        "setting 2: reach",
        &tr,
        opts,
        false,
    )?;
    Ok((a, r, ta))
}

/// The per-clip tables `demo --hri` prints: one for each setting.
pub fn table(avoid: &AvoidReport, reach: &ReachReport, radius: f64) -> String {
    let mut out = format!(
        "setting 1: avoid (r = {radius:.3} m): TCP outside the ball at arrival in {:.1}% of {} clips\nclip  closest hand-TCP (m)\n",
        100.0 * avoid.outside_ball_at_arrival,
        avoid.clips
    );
    for (k, d) in avoid.closest_hand_tcp_m.iter().enumerate() {
        out += &format!("{k:>4}  {d:>10.3}\n");
    }
    out += &format!(
        "setting 2: reach: median final TCP distance {:.2} cm (the model's 100%-stage error {:.2} cm)\nclip  final distance (cm)\n",
        100.0 * reach.median_final_distance_m,
        reach.model_100_stage_cm
    );
    for (k, d) in reach.final_distance_m.iter().enumerate() {
        out += &format!("{k:>4}  {:>10.2}\n", 100.0 * d);
    }
    out
}
