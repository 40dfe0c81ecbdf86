//! One test clip streamed through the online predictor, frame by frame as a camera would give
//! it, drawn as a picture strip: evenly spaced frames side by side, each with the hand, the
//! predicted target (green) and the true target (blue).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use burn::prelude::Device;
use egopat3d_data::{Cache, Dataset};
use egopat3d_online::draw::{draw_prediction, save_png};
use egopat3d_online::{
    Frame, FrameSource, Prediction, Predictor, PredictorOptions, SourceFrame, StreamId,
};
use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::model_config::post_config;
use image::{Rgb, RgbImage, imageops};

/// Frames in the strip.
pub const STRIP_FRAMES: usize = 6;
/// Height of each frame in the strip, pixels.
const STRIP_HEIGHT: u32 = 180;
/// Gap between frames, pixels.
const GAP: u32 = 4;

/// What streaming the clip gave.
#[derive(Debug, Clone)]
pub struct StreamedClip {
    /// `scene/recording` and first frame of the clip.
    pub name: String,
    /// Frames streamed.
    pub frames: usize,
    /// Error of the first and of the last frame's target, metres.
    pub first_last_error: [f64; 2],
    /// Mean time per frame of the predictor, ms.
    pub ms_per_frame: f64,
}

/// Streams a clip's frames one by one, as a camera would give them, through
/// `predictor` on `stream` (reset first); `each` sees every frame, its prediction and the
/// predictor's time for it. Returns the frames streamed.
pub fn stream_clip(
    predictor: &mut Predictor,
    stream: StreamId,
    source: &FrameSource,
    mut each: impl FnMut(usize, &SourceFrame, &Prediction, Duration) -> anyhow::Result<()>,
) -> anyhow::Result<usize> {
    predictor.reset(stream);
    for i in 0..source.len() {
        let frame = source.frame(i)?;
        let input = Frame {
            image: frame.image.clone(),
            landmarks: frame.landmarks.clone(),
            index: Some(i as u64),
        };
        let started = Instant::now();
        let p = predictor
            .predict(stream, input)
            .with_context(|| format!("predicting frame {i} of {}", frame.name))?;
        each(i, &frame, &p, started.elapsed())?;
    }
    Ok(source.len())
}

/// Streams clip `index` of `split` through a predictor loaded from `checkpoint` and writes the
/// strip to `out` (PNG).
pub fn stream_clip_strip(
    config: &ExperimentConfig,
    checkpoint: &Path,
    dataset: Dataset,
    cache: &Cache,
    (split, index): (&str, usize),
    out: &Path,
) -> anyhow::Result<StreamedClip> {
    let device = Device::flex();
    let mut predictor =
        Predictor::from_checkpoint(config, checkpoint, PredictorOptions::default(), &device)?;
    let source = FrameSource::dataset_clip(config, dataset, cache, split, index)?;
    let intrinsics = post_config(config).intrinsics;
    let n = source.len();
    let picked: Vec<usize> = (0..STRIP_FRAMES.min(n))
        .map(|k| k * (n - 1) / (STRIP_FRAMES.min(n) - 1).max(1))
        .collect();
    let mut tiles = Vec::new();
    let mut errors = Vec::new();
    let mut name = String::new();
    stream_clip(&mut predictor, StreamId(0), &source, |i, frame, p, _| {
        if i == 0 {
            name = frame.name.clone();
        }
        if let Some(gt) = frame.ground_truth {
            errors.push(distance(p.target, gt));
        }
        if picked.contains(&i) {
            let mut image = frame.image.to_rgb8();
            draw_prediction(&mut image, p, frame.ground_truth, &intrinsics);
            tiles.push(tile(&image, i, n));
        }
        Ok(())
    })?;
    save_png(&strip(&tiles), out)?;
    let profile = predictor.profile();
    Ok(StreamedClip {
        name,
        frames: n,
        first_last_error: [
            errors.first().copied().unwrap_or(f64::NAN),
            errors.last().copied().unwrap_or(f64::NAN),
        ],
        ms_per_frame: profile.total_ms(),
    })
}

/// A frame scaled to the strip's height with a progress bar under it (how far into the clip).
fn tile(image: &RgbImage, i: usize, n: usize) -> RgbImage {
    let width = (image.width() * STRIP_HEIGHT / image.height().max(1)).max(1);
    let mut t = imageops::resize(image, width, STRIP_HEIGHT, imageops::FilterType::Triangle);
    let done = (width as usize * (i + 1) / n.max(1)) as u32;
    for y in STRIP_HEIGHT - 4..STRIP_HEIGHT {
        for x in 0..width {
            let c = if x < done {
                [255, 200, 0]
            } else {
                [40, 40, 40]
            };
            t.put_pixel(x, y, Rgb(c));
        }
    }
    t
}

/// Tiles side by side on a dark background.
fn strip(tiles: &[RgbImage]) -> RgbImage {
    let width: u32 = tiles.iter().map(RgbImage::width).sum::<u32>()
        + GAP * (tiles.len() as u32).saturating_sub(1);
    let mut out = RgbImage::from_pixel(width.max(1), STRIP_HEIGHT, Rgb([20, 20, 20]));
    let mut x = 0;
    for t in tiles {
        imageops::overlay(&mut out, t, i64::from(x), 0);
        x += t.width() + GAP;
    }
    out
}

/// Euclidean distance, metres.
fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
}
