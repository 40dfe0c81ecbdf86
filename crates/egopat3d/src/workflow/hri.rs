//! `egopat3d demo --hri`: every test clip of a synthetic set streamed through the online
//! predictor, its predictions (timestamped at capture plus the predictor's own time) and the
//! hand's true fingertip path brought into one frame with the clip's odometry and a fixed
//! head-camera calibration, then both of the paper's settings run on the simulated UR10e.

use std::path::{Path, PathBuf};

use anyhow::Context;
use burn::prelude::Device;
use egopat3d_data::ground_truth::Mat4;
use egopat3d_data::layout::CAMERA_FPS;
use egopat3d_data::synth::read_hand_path;
use egopat3d_data::{Cache, Dataset};
use egopat3d_online::{FrameSource, Predictor, PredictorOptions, StreamId};
use egopat3d_robot::behaviour::Prediction;
use egopat3d_robot::hri::{self, AvoidReport, Clip, HriOptions, ReachReport};
use egopat3d_robot::pose::{Transform, Vec3, dist};
use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_serve::{FrameView, RobotView, ViewSender};

use super::strip::stream_clip;

/// The head camera in the robot's base frame, up to the translation each clip is placed with:
/// camera x (right) -> base x, camera z (forward) -> base y, camera y (down) -> base -z; the
/// wearer faces the robot across the table.
pub const CAMERA_TO_BASE: Transform = Transform {
    rot: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
    trans: [0.0; 3],
};

/// After a clip the wearer holds the hand on the target this long (s): the camera keeps running,
/// the last prediction (the clip's 100% stage) is repeated at camera rate, so the watchdog does not
/// stop a reach that is still on its way.
pub const HOLD_S: f64 = 2.0;

/// The TCP starts this fraction of r straight above each clip's true target: within r, so every
/// clip calls for a retreat in setting 1, and far enough for setting 2 to travel.
pub const START_FRACTION: f64 = 0.9;

/// What `demo --hri` measured.
#[derive(Debug)]
pub struct HriOutcome {
    /// Setting 1's figures.
    pub avoid: AvoidReport,
    /// Setting 2's figures.
    pub reach: ReachReport,
    /// The ball's radius r (m).
    pub radius: f64,
    /// The predictor's mean time per frame (s): the latency r is sized for.
    pub latency_s: f64,
    /// The prediction's uncertainty the avoid ball is grown by (m): the predictor's
    /// 95th-percentile last-frame error on the validation split.
    pub margin: f64,
    /// The two pictures (avoid, reach).
    pub pictures: [PathBuf; 2],
}

/// A streamed clip in one fixed frame: the camera of the clip's first step, base-oriented.
fn clip_in_base(
    poses: &[Mat4],
    predictions: &[(f64, [f64; 3], f64)],
    hand: &[[f64; 3]],
    target: [f64; 3],
) -> Clip {
    let to_base = |step: usize, p: [f64; 3]| -> Vec3 {
        let o = &poses[step];
        CAMERA_TO_BASE.apply(std::array::from_fn(|r| {
            o[r][0] * p[0] + o[r][1] * p[1] + o[r][2] * p[2] + o[r][3]
        }))
    };
    Clip {
        predictions: predictions
            .iter()
            .enumerate()
            .map(|(step, &(t, p, confidence))| Prediction {
                t,
                target: to_base(step, p),
                confidence,
            })
            .collect(),
        hand: hand
            .iter()
            .enumerate()
            .map(|(step, &p)| (step as f64 / CAMERA_FPS, to_base(step, p)))
            .collect(),
        target: CAMERA_TO_BASE.apply(target),
    }
}

/// Streams every clip of `split` through the model of `config` at `checkpoint` and runs both
/// settings with the TCP starting `start_fraction` of r above each true target; the pictures go
/// into `out`. With `view`, the streamed frames, one clip after the other at the camera's rate,
/// go to the live view / recording.
pub fn run_hri(
    config: &ExperimentConfig,
    checkpoint: &Path,
    (dataset, cache): (&Dataset, &Cache),
    (split, landmarks_file): (&str, &Path),
    start_fraction: f64,
    out: &Path,
    view: Option<&ViewSender>,
) -> anyhow::Result<HriOutcome> {
    anyhow::ensure!(
        start_fraction > 0.0 && start_fraction < 1.0,
        "--start-fraction {start_fraction}: the TCP must start inside the ball, a fraction in (0, 1) of r"
    );
    let device = Device::flex();
    let mut predictor =
        Predictor::from_checkpoint(config, checkpoint, PredictorOptions::default(), &device)?;
    let margin = retreat_margin(&mut predictor, config, (dataset, cache))?;
    let clips = dataset.clips(split)?.clips;
    anyhow::ensure!(!clips.is_empty(), "split `{split}` has no clips");
    let bar = egopat3d_data::progress::bar(clips.len() as u64, "streaming", "clips");
    let (mut runs, mut time, mut frames) = (Vec::new(), 0.0, 0usize);
    let start_ns = egopat3d_serve::unix_ns();
    // each clip's first frame in the stream the view shows
    let mut firsts = Vec::with_capacity(clips.len());
    for (index, clip) in clips.iter().enumerate() {
        let source = FrameSource::dataset_clip(config, dataset.clone(), cache, split, index)?;
        let (mut predictions, mut done) = (Vec::new(), 0.0f64);
        firsts.push(frames);
        stream_clip(&mut predictor, StreamId(0), &source, |i, frame, p, took| {
            if let Some(view) = view {
                view.frame(FrameView {
                    stream: 0,
                    time_ns: start_ns + ((frames + i) as f64 * 1e9 / CAMERA_FPS) as u64,
                    image: frame.image.to_rgb8(),
                    prediction: p.clone(),
                    truth: frame.ground_truth,
                    latency_ms: Some(1e3 * took.as_secs_f64()),
                    drops: None,
                });
            }
            // Frames are processed one after the other: a frame's prediction is out when the
            // predictor is free and the frame captured, plus the predictor's time for it.
            let latency = took.as_secs_f64();
            time += latency;
            done = done.max(i as f64 / CAMERA_FPS) + latency;
            predictions.push((done, p.target, p.confidence));
            Ok(())
        })?;
        frames += predictions.len();
        let hold = (HOLD_S * CAMERA_FPS).round() as usize;
        if let Some(&(t, p, confidence)) = predictions.last() {
            predictions.extend((1..=hold).map(|k| (t + k as f64 / CAMERA_FPS, p, confidence)));
        }
        let tips = read_hand_path(landmarks_file, &clip.scene, &clip.recording)?;
        let mut hand = tips
            .get(clip.start..clip.end)
            .with_context(|| {
                format!(
                    "{}: {} fingertip points, clip {}/{} needs frames {}..={}",
                    landmarks_file.display(),
                    tips.len(),
                    clip.scene,
                    clip.recording,
                    clip.start + 1,
                    clip.end
                )
            })?
            .to_vec();
        let mut poses = dataset.clip_poses(clip)?;
        // The hold: the hand and the head stay where the clip ended.
        if let (Some(&tip), Some(&pose)) = (hand.last(), poses.last()) {
            hand.extend(std::iter::repeat_n(tip, hold));
            poses.extend(std::iter::repeat_n(pose, hold));
        }
        runs.push(clip_in_base(&poses, &predictions, &hand, clip.target));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let latency_s = time / frames.max(1) as f64;
    let mut options = HriOptions::new(latency_s)?;
    options.start_fraction = start_fraction;
    options.behaviour.uncertainty = margin;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (avoid, reach, traces) = hri::evaluate_and_draw(&runs, &options, out)?;
    if let Some(view) = view {
        show_traces(view, &traces, &firsts, start_ns, options.behaviour.radius);
    }
    Ok(HriOutcome {
        avoid,
        reach,
        radius: options.behaviour.radius,
        margin,
        latency_s,
        pictures: [out.join("hri_avoid.png"), out.join("hri_reach.png")],
    })
}

/// The 95th percentile of the predictor's error at the last frame (the 100% stage) over the
/// clips of the config's validation split, never the clips the settings are then scored on:
/// avoid treats a predicted target within r plus this as inside the ball (it starts retreating
/// sooner, and keeps on until the prediction is this much beyond r), so that the true target is
/// outside r too when the prediction is that far off.
fn retreat_margin(
    predictor: &mut Predictor,
    config: &ExperimentConfig,
    (dataset, cache): (&Dataset, &Cache),
) -> anyhow::Result<f64> {
    let split = &config.data.val_split;
    let clips = dataset.clips(split)?.clips;
    let bar = egopat3d_data::progress::bar(clips.len() as u64, "calibrating", "clips");
    let mut errors = Vec::with_capacity(clips.len());
    for index in 0..clips.len() {
        let source = FrameSource::dataset_clip(config, dataset.clone(), cache, split, index)?;
        let mut last = None;
        stream_clip(predictor, StreamId(0), &source, |_, frame, p, _| {
            last = frame.ground_truth.map(|gt| dist(p.target, gt));
            Ok(())
        })?;
        errors.extend(last);
        bar.inc(1);
    }
    bar.finish_and_clear();
    anyhow::ensure!(
        !errors.is_empty(),
        "split `{split}` has no clip to calibrate on"
    );
    errors.sort_by(f64::total_cmp);
    Ok(errors[(errors.len() * 95).div_ceil(100) - 1])
}

/// The simulated arm of setting 1 in the view, clip by clip at its frames' times (base frame):
/// the TCP with its ball, the hand and the true target, at about the camera's rate.
fn show_traces(
    view: &ViewSender,
    traces: &[hri::Trace],
    firsts: &[usize],
    start_ns: u64,
    radius: f64,
) {
    for (trace, &first) in traces.iter().zip(firsts) {
        let clip_ns = start_ns + (first as f64 * 1e9 / CAMERA_FPS) as u64;
        let mut next = 0.0;
        for &(t, tcp) in &trace.tcp {
            if t < next {
                continue;
            }
            next = t + 1.0 / CAMERA_FPS;
            let hand = (!trace.hand.is_empty()).then(|| hri::hand_at(&trace.hand, t));
            view.robot(RobotView {
                time_ns: clip_ns + (t.max(0.0) * 1e9) as u64,
                frame_id: "base".into(),
                tcp,
                ball: Some(radius),
                hand,
                target: Some(trace.target),
                state_json:
                    serde_json::json!({"setting": "avoid", "t": t, "tcp": tcp, "hand": hand})
                        .to_string(),
            });
        }
    }
}
