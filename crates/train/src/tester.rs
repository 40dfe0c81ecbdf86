//! Testing a checkpoint: every clip of a split at batch 1 (Burn's whole-clip forward or the
//! kernels' streaming step, per `[inference]`), optional post-processing, written as the authors' result folder.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::module::Module;
use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::head::{Decoder, Heads};
use egopat3d_model::model::Egopat3dNet;
use egopat3d_model::network::Network;
use indicatif::ProgressBar;

use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::inference::host_positions;
use egopat3d_runtime::world::{World, fingerprint};
use egopat3d_runtime::{InferenceNet, RuntimeError, checkpoint, model_config};

use crate::error::{Result, TrainError, io};
use crate::input::{ClipLoader, Inputs, PointLoader, collate, full_batch};

/// What to test and where to write.
#[derive(Debug, Clone, Default)]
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
    /// The job this process is a rank of (alone by default): the ranks share the recordings and
    /// write the folder one process writes.
    pub world: Arc<World>,
}

/// What a test run did (across the job's ranks).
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
    let engine = TestEngine::new(config, (dataset, cache), &options.checkpoint, device)?;
    run(config, dataset, options, engine, device)
}

/// `test` with another system's network: `positions` gives clip `index`'s decoded points (x y z
/// per frame) for the frames and landmarks `ClipLoader` feeds it; post-processing and the result
/// folder are `test`'s (`options.checkpoint` is not read).
pub fn test_positions<'a>(
    config: &ExperimentConfig,
    (dataset, cache): (&'a Dataset, &'a Cache),
    options: &TestOptions,
    positions: impl FnMut(usize, &Clip) -> Result<Vec<f32>> + 'a,
    device: &Device,
) -> Result<TestRun> {
    let engine = TestEngine::Given(Box::new(positions), ClipLoader::new(dataset, cache, config));
    run(config, dataset, options, engine, device)
}

/// The shared loop of `test` and `test_positions`: this rank's recordings, post-processed and
/// written as the authors' result folder.
fn run(
    config: &ExperimentConfig,
    dataset: &Dataset,
    options: &TestOptions,
    mut engine: TestEngine,
    device: &Device,
) -> Result<TestRun> {
    let world = &options.world;
    let started_as = format!("{}\n{options:?}", config.to_toml());
    world.check_same("config and flags", fingerprint(started_as.as_bytes()))?;
    let clips = dataset.clips(&options.split)?.clips;
    if clips.is_empty() {
        return Err(TrainError::EmptySplit {
            split: options.split.clone(),
            skipped: 0,
        });
    }
    if world.is_root() {
        prepare_out(&options.out, options.overwrite)?;
    }
    // No rank writes before rank 0 has checked the folder.
    world.barrier();
    let mine = by_recording(&clips, world);
    let decoder = model_config::head_config(config).decoder(device)?;
    let mut post = model_config::post_config(config);
    post.enabled &= !options.no_post;
    let bar = progress_bar(options.progress && world.is_root(), mine.len() as u64);
    let started = Instant::now();
    let mut frames = 0;
    for &index in &mine {
        let clip = &clips[index];
        let predicted = engine.predict((index, clip), config, &decoder, device)?;
        let points = post.apply(&predicted.points, &predicted.hands, &predicted.depths);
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
    let mut done = [frames as f64];
    world.sum(&mut done);
    let seconds = started.elapsed().as_secs_f64();
    if world.is_root() {
        config.save_beside(&options.out)?;
    }
    Ok(TestRun {
        clips: clips.len(),
        frames: done[0] as usize,
        frames_per_second: done[0] / seconds.max(1e-9),
    })
}

/// This rank's clips (indices into `clips`): whole recordings, shared round robin in the order
/// they first appear.
fn by_recording(clips: &[Clip], world: &World) -> Vec<usize> {
    let mut recordings: Vec<(&str, &str)> = Vec::new();
    (0..clips.len())
        .filter(|&i| {
            let key = (clips[i].scene.as_str(), clips[i].recording.as_str());
            let k = recordings
                .iter()
                .position(|r| *r == key)
                .unwrap_or_else(|| {
                    recordings.push(key);
                    recordings.len() - 1
                });
            world.owns(k)
        })
        .collect()
}

/// How `test` runs the network of `model.network`.
enum TestEngine<'a> {
    /// The RGB network on the `[inference]` engine, fed through the caches.
    Rgb(InferenceNet, ClipLoader<'a>),
    /// The point-cloud network (Burn), fed drawn points.
    PointCloud(Box<Network>, Inputs<'a>),
    /// EgoPAT3Dv2_Full (Burn), fed frames and drawn points.
    Full(Box<Egopat3dNet>, ClipLoader<'a>, PointLoader<'a>),
    /// Another system's positions for each clip (`test_positions`), beside the loaded inputs.
    Given(PositionsOf<'a>, ClipLoader<'a>),
}

/// Clip `index`'s decoded points, x y z per frame, from another system.
type PositionsOf<'a> = Box<dyn FnMut(usize, &Clip) -> Result<Vec<f32>> + 'a>;

/// One clip's predicted points, hand positions (for post-processing) and ground truth.
struct Predicted {
    points: Vec<[f64; 3]>,
    hands: Vec<[f64; 2]>,
    depths: Vec<Option<f64>>,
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
            Network::Rgb(model) if model.pointcloud.is_some() => {
                tracing::info!("testing EgoPAT3Dv2_Full with burn (frames and point clouds)");
                TestEngine::Full(
                    Box::new(model),
                    ClipLoader::new(dataset, cache, config),
                    PointLoader::new(dataset, config)?,
                )
            }
            Network::Rgb(model) => {
                let net = InferenceNet::new(&config.inference.exact(), model, device)?;
                tracing::info!("testing with {}", net.describe());
                TestEngine::Rgb(net, ClipLoader::new(dataset, cache, config))
            }
            net => TestEngine::PointCloud(Box::new(net), Inputs::new(dataset, cache, config)?),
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
        let (values, hands, depths, target) = match self {
            TestEngine::Rgb(net, loader) => {
                let sample = loader.load(clip)?;
                let input = collate(&[&sample], 1, config.input.size, device);
                let values = net.clip_positions(input.frames, input.landmarks, decoder)?;
                let hands = sample.hand.iter().map(|h| h.map(f64::from)).collect();
                (values, hands, sample.hand_depth, sample.target)
            }
            TestEngine::Given(positions, loader) => {
                let sample = loader.load(clip)?;
                let values = positions(index, clip)?;
                if values.len() != 3 * sample.len {
                    return Err(TrainError::PositionCount {
                        scene: clip.scene.clone(),
                        recording: clip.recording.clone(),
                        start: clip.start,
                        got: values.len(),
                        expected: 3 * sample.len,
                    });
                }
                let hands = sample.hand.iter().map(|h| h.map(f64::from)).collect();
                (values, hands, sample.hand_depth, sample.target)
            }
            TestEngine::Full(net, frames, points) => {
                let (input, cloud, mut samples) =
                    full_batch((frames, points), &[(index, clip)], (0, 1), config, device)?;
                let output =
                    net.forward_full_clip(input.frames, input.landmarks, &cloud, Heads::Target)?;
                let values = host_positions(output.position(decoder).into_data())?;
                let sample = samples.pop().unwrap_or_default();
                let hands = sample.hand.iter().map(|h| h.map(f64::from)).collect();
                (values, hands, sample.hand_depth, sample.target)
            }
            TestEngine::PointCloud(net, inputs) => {
                let (output, _, mut truth) =
                    inputs.forward(net, &[(index, clip)], (0, 1), config, device)?;
                let values = host_positions(output.position(decoder).into_data())?;
                let target = truth.pop().unwrap_or_default();
                let n = target.len();
                (values, vec![[0.0; 2]; n], vec![None; n], target)
            }
        };
        Ok(Predicted {
            points: values
                .chunks_exact(3)
                .map(|p| [p[0], p[1], p[2]].map(f64::from))
                .collect(),
            hands,
            depths,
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
