//! The training loop: Adam with L2 weight decay (torch.optim.Adam), StepLR per epoch, padded
//! 25-frame train clips, a validation loss and an atomic checkpoint each epoch, and `--resume`.
//! A step runs `train.accumulate` micro-batches on each of `train.devices` (Burn's multi-device
//! pattern: the model forked to each device, the gradients brought to the first and summed, one
//! optimizer step there).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::head::Decoder;
use egopat3d_model::loss::LossConfig;
use egopat3d_model::network::Network;
use indicatif::ProgressBar;

use egopat3d_runtime::checkpoint::{self, TrainState};
use egopat3d_runtime::config::{ExperimentConfig, Select};
use egopat3d_runtime::metrics::{EpochMetrics, write_log};
use egopat3d_runtime::model_config;
use egopat3d_runtime::optimizer::optimizer;
use egopat3d_runtime::seed::seeded;
use egopat3d_runtime::world::{World, fingerprint};

use egopat3d_runtime::RuntimeError;

use crate::distributed::sum_across;
use crate::error::{Result, TrainError, io};
use crate::input::{Inputs, batches, epoch_order, mix_seed};

/// Where and how to train.
#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// The run folder: config, metrics log, checkpoints.
    pub out: PathBuf,
    /// Continue from the newest checkpoint in `out` (a fresh run when there is none).
    pub resume: bool,
    /// Draw a progress bar.
    pub progress: bool,
    /// The job this process is a rank of (alone by default): the step's micro-batches are
    /// shared among the ranks and rank 0 alone writes.
    pub world: Arc<World>,
}

/// What a training run left behind.
#[derive(Debug, Clone)]
pub struct TrainRun {
    /// The newest checkpoint folder.
    pub checkpoint: PathBuf,
    /// Metrics of every epoch (including those of a resumed-from run).
    pub metrics: Vec<EpochMetrics>,
}

/// The train split's clips that fit the clip window, and the validation split's clips.
fn split_clips(config: &ExperimentConfig, dataset: &Dataset) -> Result<(Vec<Clip>, Vec<Clip>)> {
    let usable = |split: &str| -> Result<Vec<Clip>> {
        let index = dataset.clips(split)?;
        if index.clips.is_empty() {
            return Err(TrainError::EmptySplit {
                split: split.to_string(),
                skipped: index.skipped.len(),
            });
        }
        Ok(index.clips)
    };
    let all = usable(&config.data.train_split)?;
    let total = all.len();
    let train: Vec<Clip> = all
        .into_iter()
        .filter(|c| c.len() <= config.train.clip_frames)
        .collect();
    if train.is_empty() {
        return Err(TrainError::EmptySplit {
            split: config.data.train_split.clone(),
            skipped: total,
        });
    }
    if train.len() < total {
        tracing::info!(
            "{} of {total} {} clips are longer than train.clip_frames = {} and are dropped",
            total - train.len(),
            config.data.train_split,
            config.train.clip_frames
        );
    }
    Ok((train, usable(&config.data.val_split)?))
}

/// The devices a step's micro-batches run on (plain; the first holds the model): `train.devices`,
/// else `device` alone.
fn replicas(config: &ExperimentConfig, device: &Device) -> Result<Vec<Device>> {
    if config.train.devices.is_empty() {
        return Ok(vec![device.clone()]);
    }
    let devices = config
        .train
        .devices
        .iter()
        .map(|name| egopat3d_runtime::device::open(name))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    tracing::info!(
        "training on {} devices ({}), the model and the optimizer on the first",
        devices.len(),
        config.train.devices.join(", ")
    );
    Ok(devices)
}

/// Trains `config` on `dataset` into `options.out`, on `device` (plain; autodiff is added here),
/// or on `train.devices` when the config names them.
pub fn train(
    config: &ExperimentConfig,
    dataset: &Dataset,
    cache: &Cache,
    options: &TrainOptions,
    device: &Device,
) -> Result<TrainRun> {
    let world = &options.world;
    let started_as = format!("{}\nresume = {}", config.to_toml(), options.resume);
    world.check_same("config", fingerprint(started_as.as_bytes()))?;
    // the run's config and its checkpoints' record the device it trains on
    let config = &{
        let mut c = config.clone();
        c.train.device = Some(format!("{device:?}"));
        c
    };
    let mut inputs = Inputs::new(dataset, cache, config)?;
    let run = &options.out;
    std::fs::create_dir_all(run).map_err(io(run, "creating the run folder"))?;
    let (train_clips, val_clips) = split_clips(config, dataset)?;
    let replicas = replicas(config, device)?;
    let device = &replicas[0];
    let autodiff = device.clone().autodiff();
    let head = model_config::head_config(config);
    let decoders = replicas
        .iter()
        .map(|d| Ok((d.clone().autodiff(), head.decoder(d)?)))
        .collect::<Result<Vec<_>>>()?;
    let decoder = decoders[0].1.clone();
    let loss = model_config::loss_config(config);

    let mut model = model_config::init_network(config, &autodiff)?;
    let mut optim = optimizer(config);
    let mut state = TrainState {
        epochs_done: 0,
        steps: 0,
        seed: config.train.seed,
        metrics: Vec::new(),
    };
    if options.resume
        && let Some(dir) = checkpoint::latest(run)?
    {
        check_resumable(&dir, config)?;
        model = checkpoint::load_network_weights(&dir, model)?;
        (optim, state) = checkpoint::load_training(&dir, optim)?;
        tracing::info!(
            "resuming {} after epoch {}",
            run.display(),
            state.epochs_done
        );
    } else if checkpoint::latest(run)?.is_some() {
        return Err(RuntimeError::Checkpoint {
            path: run.clone(),
            message:
                "already holds checkpoints; pass --resume to continue, or choose another --out"
                    .into(),
        }
        .into());
    }
    if world.is_root() {
        config.save_beside(run)?;
    }
    if world.size() > 1 {
        tracing::info!(
            "rank {} of {}: {} micro-batches of {} clips a step across the job",
            world.rank(),
            world.size(),
            config.train.micro_batches() * world.size(),
            config.train.batch_size
        );
    }

    let t = &config.train;
    let remaining: usize = (state.epochs_done..t.epochs)
        .map(|_| {
            batches(&(0..train_clips.len()).collect::<Vec<_>>(), t.batch_size)
                .iter()
                .map(Vec::len)
                .sum::<usize>()
        })
        .sum();
    let bar = progress_bar(options.progress && world.is_root(), remaining as u64);
    let mut last = checkpoint::latest(run)?.unwrap_or_else(|| run.clone());
    for epoch in state.epochs_done..t.epochs {
        let started = Instant::now();
        let mut lr = t.lr_at(epoch);
        let order = epoch_order(t.seed, epoch, train_clips.len());
        let (mut sum, mut count, mut clips) = (0.0, 0usize, 0usize);
        let micro = batches(&order, t.batch_size);
        for (step, group) in micro.chunks(t.micro_batches() * world.size()).enumerate() {
            lr = t.lr_at_step(epoch, state.steps);
            let step_clips: usize = group.iter().map(Vec::len).sum();
            let mut accumulator = GradientsAccumulator::<Network>::new();
            let mut value = 0.0;
            // This rank's micro-batches, in rounds of one per device: every device's forward
            // and backward are queued before any result is read back, so the devices work at
            // the same time.
            let mine: Vec<usize> = (0..group.len()).filter(|&m| world.owns(m)).collect();
            for round in mine.chunks(decoders.len()) {
                let mut pending = Vec::with_capacity(round.len());
                for (k, &m) in round.iter().enumerate() {
                    let batch = &group[m];
                    let (replica, decoder) = &decoders[k];
                    let net = if *replica == autodiff {
                        model.clone()
                    } else {
                        model.clone().fork(replica)
                    };
                    let items: Vec<_> = batch.iter().map(|&i| (i, &train_clips[i])).collect();
                    let shape = (epoch, t.clip_frames);
                    // Dropout and drop-path draw from Burn's one generator: seeded per
                    // micro-batch, and no other seeded draw (another run in this process) in
                    // between. The first micro-batch of a step keeps a plain step's seed.
                    let seed = match m {
                        0 => mix_seed(&[t.seed, epoch as u64, step as u64]),
                        m => mix_seed(&[t.seed, epoch as u64, step as u64, m as u64]),
                    };
                    let (output, targets, _) = seeded(replica, seed, || {
                        inputs.forward(&net, &items, shape, config, replica)
                    })?;
                    let parts = loss.loss(&output, &targets, decoder)?;
                    // Each micro-batch's mean loss weighted by its share of the step's clips:
                    // the summed gradients are those of the step's mean loss.
                    let weight = batch.len() as f64 / step_clips as f64;
                    let total = if group.len() == 1 {
                        parts.total.clone()
                    } else {
                        parts.total.clone() * weight
                    };
                    let grads = GradientsParams::from_grads(total.backward(), &net);
                    pending.push((parts.total, weight, grads));
                }
                for (total, weight, grads) in pending {
                    let v = scalar(&total);
                    if !v.is_finite() {
                        return Err(TrainError::Diverged {
                            epoch: epoch + 1,
                            step,
                            value: v,
                        });
                    }
                    value += v * weight;
                    accumulator.accumulate(&model, grads.to_device(&autodiff, &model));
                }
            }
            let grads = sum_across(world, &model, accumulator.grads(), device, &autodiff);
            let mut summed = [value];
            world.sum(&mut summed);
            let value = summed[0];
            model = optimizer_step(&mut optim, lr, model, grads);
            if decoders.iter().any(|(d, _)| *d != autodiff) {
                // Forks move the shared BatchNorm statistics to their device: back to the first.
                model = model.fork(&autodiff);
            }
            sum += value;
            count += 1;
            clips += step_clips;
            state.steps += 1;
            bar.inc(step_clips as u64);
            bar.set_message(format!(
                "epoch {}/{} loss {:.4} lr {lr:.2e}",
                epoch + 1,
                t.epochs,
                sum / count as f64
            ));
        }
        // Rank 0 validates and writes; the others take its figures (summed with their zeros).
        let mut validation = [0.0, 0.0];
        if world.is_root() {
            let (loss, position) = validate(
                &model.valid(),
                &val_clips,
                &mut inputs,
                config,
                (&loss, &decoder),
                device,
            )?;
            validation = [loss, position];
        }
        world.sum(&mut validation);
        let [val_loss, val_position] = validation;
        let metrics = EpochMetrics {
            epoch: epoch + 1,
            train_loss: sum / count.max(1) as f64,
            val_loss,
            val_position,
            lr,
            clips,
            seconds: started.elapsed().as_secs_f64(),
        };
        if world.is_root() {
            tracing::info!(
                "epoch {}/{}: train loss {:.4}, val loss {:.4} (position {:.4}), lr {lr:.2e}, {:.1} s",
                metrics.epoch,
                t.epochs,
                metrics.train_loss,
                val_loss,
                val_position,
                metrics.seconds
            );
        }
        state.epochs_done = epoch + 1;
        let lowest = val_loss.is_finite()
            && state
                .metrics
                .iter()
                .all(|m| !m.val_loss.is_finite() || val_loss < m.val_loss);
        state.metrics.push(metrics);
        if world.is_root() {
            // the best first: an interrupted run resumes at an epoch whose best is written
            if t.select == Select::ValLoss && lowest {
                checkpoint::save_best_network(run, &model, &state, config)?;
            }
            last = checkpoint::save_network(run, &model, &optim, &state, config)?;
            write_log(run, &state.metrics)?;
        }
    }
    bar.finish_and_clear();
    Ok(TrainRun {
        checkpoint: last,
        metrics: state.metrics,
    })
}

/// Mean validation loss and position term over `clips` (eval mode, batches of train.batch_size;
/// points drawn as in epoch 0).
fn validate(
    model: &Network,
    clips: &[Clip],
    inputs: &mut Inputs,
    config: &ExperimentConfig,
    (loss, decoder): (&LossConfig, &Decoder),
    device: &Device,
) -> Result<(f64, f64)> {
    let (mut total, mut position, mut n) = (0.0, 0.0, 0usize);
    let indexed: Vec<(usize, &Clip)> = clips.iter().enumerate().collect();
    for chunk in indexed.chunks(config.train.batch_size) {
        let (output, targets, _) = inputs.forward(model, chunk, (0, 1), config, device)?;
        let parts = loss.loss(&output, &targets, decoder)?;
        total += scalar(&parts.total) * chunk.len() as f64;
        position += scalar(&parts.position) * chunk.len() as f64;
        n += chunk.len();
    }
    Ok((total / n.max(1) as f64, position / n.max(1) as f64))
}

/// One optimizer step with `grads` on the network's own module (parameter paths as a lone
/// network has them, so optimizer states are what they always were).
pub(crate) fn optimizer_step(
    optim: &mut ModuleOptimizer,
    lr: f64,
    model: Network,
    grads: GradientsParams,
) -> Network {
    match model {
        Network::Rgb(m) => Network::Rgb(optim.step(lr, m, grads)),
        Network::PointCloud(m) => Network::PointCloud(optim.step(lr, m, grads)),
    }
}

/// The value of a one-element tensor.
fn scalar(t: &Tensor<1>) -> f64 {
    t.clone().into_scalar::<f32>() as f64
}

/// A resumed run must use the checkpoint's config (only `train.epochs` may grow).
fn check_resumable(dir: &Path, config: &ExperimentConfig) -> Result<()> {
    let mut saved = checkpoint::saved_config(dir)?;
    saved.train.epochs = config.train.epochs;
    saved.data = config.data.clone();
    // The device is recorded, not a setting: a run may resume on another.
    saved.train.device = config.train.device.clone();
    // Other devices of the same number run the same micro-batches.
    if saved.train.devices.len() == config.train.devices.len() {
        saved.train.devices = config.train.devices.clone();
    }
    if saved != *config {
        return Err(RuntimeError::Checkpoint {
            path: dir.to_path_buf(),
            message: "was trained with another config (only train.epochs, [data] and the names, not the number, of train.devices may change on --resume)".into(),
        }
        .into());
    }
    Ok(())
}

/// The training progress bar: clips done, clips/s, ETA, and the running loss.
fn progress_bar(visible: bool, clips: u64) -> ProgressBar {
    if visible {
        egopat3d_data::progress::bar(clips, "", "clips")
    } else {
        ProgressBar::hidden()
    }
}
