//! Testing a checkpoint: every clip of a split at batch 1 (Burn's whole-clip forward or the
//! kernels' streaming step, per `[inference]`), optional post-processing, written as the authors' result folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::head::Decoder;
use egopat3d_model::network::Network;
use indicatif::ProgressBar;

use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::inference::host_positions;
use egopat3d_runtime::{InferenceNet, RuntimeError, checkpoint, model_config};

use crate::error::{Result, TrainError, io};
use crate::input::{ClipLoader, Inputs, collate};

/// What to test and where to write.
#[derive(Debug, Clone)]
pub struct TestOptions {
    /// Checkpoint folder, its model.bpk, a run folder, or the authors' .pth / .safetensors.
    pub checkpoint: PathBuf,
    /// Split to predict.
    pub split: String,
    /// Result folder.
    pub out: PathBuf,
    /// Skip post-processing even if the config enables it.
    pub no_post: bool,
    /// Replace clip results already in `out`.
    pub overwrite: bool,
    /// Draw a progress bar.
    pub progress: bool,
}

/// What a test run did.
#[derive(Debug, Clone, PartialEq)]
pub struct TestRun {
    /// Clips predicted.
    pub clips: usize,
    /// Frames predicted.
    pub frames: usize,
    /// Frames per second of the network (loading, forward, decoding, post-processing).
    pub frames_per_second: f64,
}

/// Predicts every clip of `options.split` with the checkpoint and writes the result folder.
pub fn test(
    config: &ExperimentConfig,
    dataset: &Dataset,
    cache: &Cache,
    options: &TestOptions,
    device: &Device,
) -> Result<TestRun> {
    let mut engine = TestEngine::new(config, (dataset, cache), &options.checkpoint, device)?;
    let clips = dataset.clips(&options.split)?.clips;
    if clips.is_empty() {
        return Err(TrainError::EmptySplit {
            split: options.split.clone(),
            skipped: 0,
        });
    }
    prepare_out(&options.out, options.overwrite)?;
    let decoder = model_config::head_config(config).decoder(device)?;
    let mut post = model_config::post_config(config);
    post.enabled &= !options.no_post;
    let bar = progress_bar(options.progress, clips.len() as u64);
    let started = Instant::now();
    let mut frames = 0;
    for (index, clip) in clips.iter().enumerate() {
        let predicted = engine.predict((index, clip), config, &decoder, device)?;
        let points = post.apply(&predicted.points, &predicted.hands);
        egopat3d_eval::write_clip_result(
            &options.out,
            &clip.scene,
            &clip.recording,
            clip.start,
            clip.end,
            &points,
            &predicted.target,
        )?;
        frames += predicted.target.len();
        bar.inc(1);
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    config.save_beside(&options.out)?;
    Ok(TestRun {
        clips: clips.len(),
        frames,
        frames_per_second: frames as f64 / seconds.max(1e-9),
    })
}

/// How `test` runs the network of `model.network`.
enum TestEngine<'a> {
    /// The RGB network on the `[inference]` engine, fed through the caches.
    Rgb(InferenceNet, ClipLoader<'a>),
    /// The point-cloud network (Burn), fed drawn points.
    PointCloud(Network, Inputs<'a>),
}

/// One clip's predicted points, hand positions (for post-processing) and ground truth.
struct Predicted {
    points: Vec<[f64; 3]>,
    hands: Vec<[f64; 2]>,
    target: Vec<[f64; 3]>,
}

impl<'a> TestEngine<'a> {
    /// Loads the checkpoint (eval mode) and the input pipeline.
    fn new(
        config: &ExperimentConfig,
        (dataset, cache): (&'a Dataset, &'a Cache),
        checkpoint: &Path,
        device: &Device,
    ) -> Result<Self> {
        let engine = match checkpoint::load_any_network(checkpoint, config, device)?.valid() {
            Network::Rgb(model) => {
                let net = InferenceNet::new(&config.inference, model, device)?;
                tracing::info!("testing with {}", net.describe());
                TestEngine::Rgb(net, ClipLoader::new(dataset, cache, config))
            }
            net => TestEngine::PointCloud(net, Inputs::new(dataset, cache, config)?),
        };
        Ok(engine)
    }

    /// Clip number `index` of the split, at batch 1.
    fn predict(
        &mut self,
        (index, clip): (usize, &Clip),
        config: &ExperimentConfig,
        decoder: &Decoder,
        device: &Device,
    ) -> Result<Predicted> {
        let (values, hands, target) = match self {
            TestEngine::Rgb(net, loader) => {
                let sample = loader.load(clip)?;
                let input = collate(&[&sample], 1, config.input.size, device);
                let values = net.clip_positions(input.frames, input.landmarks, decoder)?;
                let hands = sample.hand.iter().map(|h| h.map(f64::from)).collect();
                (values, hands, sample.target)
            }
            TestEngine::PointCloud(net, inputs) => {
                let (output, _, mut truth) =
                    inputs.forward(net, &[(index, clip)], (0, 1), config, device)?;
                let values = host_positions(output.position(decoder).into_data())?;
                let target = truth.pop().unwrap_or_default();
                (values, vec![[0.0; 2]; target.len()], target)
            }
        };
        Ok(Predicted {
            points: values
                .chunks_exact(3)
                .map(|p| [p[0], p[1], p[2]].map(f64::from))
                .collect(),
            hands,
            target,
        })
    }
}

/// Creates `out`; refuses one that already holds clip results unless `overwrite`.
fn prepare_out(out: &Path, overwrite: bool) -> Result<()> {
    if out.is_dir() && !overwrite && egopat3d_eval::list_clips(out).is_ok_and(|c| !c.is_empty()) {
        return Err(RuntimeError::Io {
            path: out.to_path_buf(),
            action: "writing test results",
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the folder already holds clip results (remove it or choose another --out)",
            ),
        }
        .into());
    }
    std::fs::create_dir_all(out).map_err(io(out, "creating the result folder"))?;
    Ok(())
}

/// The test progress bar.
fn progress_bar(visible: bool, clips: u64) -> ProgressBar {
    if visible {
        egopat3d_data::progress::bar(clips, "testing", "clips")
    } else {
        ProgressBar::hidden()
    }
}
