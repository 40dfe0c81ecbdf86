//! `egopat3d predict`: the online predictor over a folder of frames, a video or a dataset clip;
//! per-frame predictions as JSON lines, and optionally the frames drawn.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use egopat3d_online::LandmarkInput;
use egopat3d_online::draw::{draw_prediction, save_png};
use egopat3d_online::{
    Frame, FrameSource, HandsSetup, Prediction, Predictor, PredictorOptions, StreamId,
};
use egopat3d_runtime::config::HandSource;
use egopat3d_runtime::model_config::post_config;
use egopat3d_serve::{FrameView, View};
use serde::Serialize;

use super::common::{DatasetArgs, DeviceArgs, ViewArgs};
use super::train::{ConfigArgs, open_data};

/// Flags of `egopat3d predict`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Experiment config (default: the config saved in the checkpoint).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Dataset of `--split/--clip`.
    #[command(flatten)]
    pub dataset: DatasetArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Checkpoint folder, its model.bpk, a run folder (its newest checkpoint), or the authors' .pth / .safetensors.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// A folder of frames (.png/.jpg, in name order).
    #[arg(long, conflicts_with_all = ["video", "data", "rgb"])]
    pub frames: Option<PathBuf>,
    /// A video file, decoded with the ffmpeg CLI (apt-get install -y ffmpeg).
    #[arg(long, conflicts_with_all = ["data", "rgb"])]
    pub video: Option<PathBuf>,
    /// Split of the dataset clip.
    #[arg(long, default_value = "annotest")]
    pub split: String,
    /// Clip of the split (0-based, in the clip index's order).
    #[arg(long, default_value_t = 0)]
    pub clip: usize,
    /// JSON-lines output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Folder for the frames drawn with the hand, the prediction and the ground truth.
    #[arg(long)]
    pub draw: Option<PathBuf>,
    /// Directory with MediaPipe's .tflite files (default: config key hand.models_dir, else
    /// $EGOPAT3D_MEDIAPIPE_MODELS, else .cache/mediapipe-models).
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    #[command(flatten)]
    pub view: ViewArgs,
}

/// The frame rate of the datasets' clips, which the recording's clock follows.
const FRAME_NS: u64 = 1_000_000_000 / 30;

/// One line of the output.
#[derive(Serialize)]
struct Line<'a> {
    /// Frame name (file, or scene/recording/frame).
    name: &'a str,
    /// The prediction, when the frame could be predicted.
    #[serde(flatten)]
    prediction: Option<&'a Prediction>,
    /// Ground truth, when known.
    ground_truth: Option<[f64; 3]>,
    /// |target - ground truth|, metres.
    error: Option<f64>,
    /// Why the frame was not predicted.
    failed: Option<String>,
}

/// Runs `egopat3d predict`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args
        .config
        .for_checkpoint(&args.dataset, &args.checkpoint)?;
    if args.config.print_if_asked(&config) {
        return Ok(());
    }
    let source = match (&args.frames, &args.video) {
        (Some(dir), _) => FrameSource::frames_dir(dir)?,
        (None, Some(video)) => FrameSource::video(video)?,
        (None, None) => {
            let (dataset, cache) = open_data(&config)?;
            FrameSource::dataset_clip(&config, dataset, &cache, &args.split, args.clip)?
        }
    };
    let options = PredictorOptions {
        hands: HandsSetup::find(args.models.as_deref().or(config.hand.models_dir.as_deref())),
        ..Default::default()
    };
    let device = args.device.choose()?;
    let mut predictor = Predictor::from_checkpoint(&config, &args.checkpoint, options, &device)?;
    let intrinsics = post_config(&config).intrinsics;
    let view = View::start(&args.view.options(false, true), intrinsics)?;
    let sender = view.as_ref().map(View::sender);
    let start_ns = egopat3d_serve::unix_ns();
    let bar = egopat3d_data::progress::bar(source.len() as u64, "predicting", "frames");
    let stream = StreamId(0);
    let mut text = String::new();
    let mut errors = Vec::new();
    let mut last_failure = None;
    for i in 0..source.len() {
        bar.inc(1);
        let frame = match source.frame(i) {
            Ok(f) => f,
            Err(e) => {
                tracing::warn!("frame {i}: {e}; skipped (counted as dropped)");
                push_line(
                    &mut text,
                    &Line {
                        name: &i.to_string(),
                        prediction: None,
                        ground_truth: None,
                        error: None,
                        failed: Some(e.to_string()),
                    },
                )?;
                continue;
            }
        };
        // A model trained without landmarks (hand.source = "none") is fed no hand, as the tester does.
        let landmarks = match config.hand.source {
            HandSource::None => LandmarkInput::Given(None),
            _ => frame.landmarks.clone(),
        };
        let input = Frame {
            image: frame.image.clone(),
            landmarks,
            index: Some(i as u64),
        };
        let (prediction, failed) = match predictor.predict(stream, input) {
            Ok(p) => (Some(p), None),
            Err(e) => {
                tracing::warn!("{}: {e}", frame.name);
                last_failure = Some(e.to_string());
                (None, last_failure.clone())
            }
        };
        let error = prediction.as_ref().zip(frame.ground_truth).map(|(p, g)| {
            (0..3)
                .map(|c| (p.target[c] - g[c]).powi(2))
                .sum::<f64>()
                .sqrt()
        });
        errors.extend(error);
        push_line(
            &mut text,
            &Line {
                name: &frame.name,
                prediction: prediction.as_ref(),
                ground_truth: frame.ground_truth,
                error,
                failed,
            },
        )?;
        if let (Some(sender), Some(p)) = (&sender, &prediction) {
            sender.frame(FrameView {
                stream: stream.0,
                time_ns: start_ns + i as u64 * FRAME_NS,
                image: frame.image.to_rgb8(),
                prediction: p.clone(),
                truth: frame.ground_truth,
                latency_ms: None,
                drops: None,
            });
        }
        if let (Some(dir), Some(p)) = (&args.draw, &prediction) {
            let mut image = frame.image.to_rgb8();
            draw_prediction(&mut image, p, frame.ground_truth, &intrinsics);
            save_png(&image, &dir.join(format!("{i:06}.png")))?;
        }
    }
    bar.finish_and_clear();
    if let Some(view) = view {
        view.close()?;
    }
    if predictor.profile().frames == 0 {
        anyhow::bail!(
            "none of the {} frames could be predicted; last failure: {}",
            source.len(),
            last_failure.unwrap_or_else(|| "every frame failed to load".into())
        );
    }
    match &args.out {
        Some(out) => write_atomic(out, text.as_bytes())?,
        None => std::io::stdout().write_all(text.as_bytes())?,
    }
    let profile = predictor.profile();
    eprintln!(
        "{} frames predicted, {:.1} ms/frame (hands {:.1}, preprocess {:.1}, network {:.1}, post {:.2}){}",
        profile.frames,
        profile.total_ms(),
        profile.per_frame_ms(profile.hands),
        profile.per_frame_ms(profile.preprocess),
        profile.per_frame_ms(profile.network),
        profile.per_frame_ms(profile.post),
        if errors.is_empty() {
            String::new()
        } else {
            format!(
                "; mean error {:.4} m",
                errors.iter().sum::<f64>() / errors.len() as f64
            )
        }
    );
    Ok(())
}

/// Appends one JSON line.
fn push_line(text: &mut String, line: &Line) -> anyhow::Result<()> {
    text.push_str(&serde_json::to_string(line)?);
    text.push('\n');
    Ok(())
}

/// Writes `bytes` to `path` through a temp file in the same folder and a rename.
fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    egopat3d_data::atomic::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}
