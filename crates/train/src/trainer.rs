//! The training loop: Adam with L2 weight decay (torch.optim.Adam), StepLR per epoch, padded
//! 25-frame train clips, a validation loss and an atomic checkpoint each epoch, and `--resume`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::head::Decoder;
use egopat3d_model::loss::LossConfig;
use egopat3d_model::network::Network;
use indicatif::ProgressBar;

use egopat3d_runtime::checkpoint::{self, TrainState};
use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::metrics::{EpochMetrics, write_log};
use egopat3d_runtime::model_config;
use egopat3d_runtime::optimizer::optimizer;
use egopat3d_runtime::seed::seeded;

use egopat3d_runtime::RuntimeError;

use crate::error::{Result, TrainError, io};
use crate::input::{Inputs, batches, epoch_order, mix_seed};

/// Where and how to train.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The run folder: config, metrics log, checkpoints.
    pub out: PathBuf,
    /// Continue from the newest checkpoint in `out` (a fresh run when there is none).
    pub resume: bool,
    /// Draw a progress bar.
    pub progress: bool,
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

/// Trains `config` on `dataset` into `options.out`, on `device` (plain; autodiff is added here).
pub fn train(
    config: &ExperimentConfig,
    dataset: &Dataset,
    cache: &Cache,
    options: &TrainOptions,
    device: &Device,
) -> Result<TrainRun> {
    let mut inputs = Inputs::new(dataset, cache, config)?;
    let run = &options.out;
    std::fs::create_dir_all(run).map_err(io(run, "creating the run folder"))?;
    let (train_clips, val_clips) = split_clips(config, dataset)?;
    let autodiff = device.clone().autodiff();
    let decoder = model_config::head_config(config).decoder(device)?;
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
    config.save_beside(run)?;

    let t = &config.train;
    let remaining: usize = (state.epochs_done..t.epochs)
        .map(|_| {
            batches(&(0..train_clips.len()).collect::<Vec<_>>(), t.batch_size)
                .iter()
                .map(Vec::len)
                .sum::<usize>()
        })
        .sum();
    let bar = progress_bar(options.progress, remaining as u64);
    let mut last = checkpoint::latest(run)?.unwrap_or_else(|| run.clone());
    for epoch in state.epochs_done..t.epochs {
        let started = Instant::now();
        let lr = t.lr_at(epoch);
        let order = epoch_order(t.seed, epoch, train_clips.len());
        let (mut sum, mut count, mut clips) = (0.0, 0usize, 0usize);
        for (step, batch) in batches(&order, t.batch_size).iter().enumerate() {
            let items: Vec<_> = batch.iter().map(|&i| (i, &train_clips[i])).collect();
            let shape = (epoch, t.clip_frames);
            // Dropout and drop-path draw from Burn's one generator: seeded per step, and no other
            // seeded draw (another run in this process) in between.
            let seed = mix_seed(&[t.seed, epoch as u64, step as u64]);
            let (output, targets, _) = seeded(&autodiff, seed, || {
                inputs.forward(&model, &items, shape, config, &autodiff)
            })?;
            let parts = loss.loss(&output, &targets, &decoder)?;
            let value = scalar(&parts.total);
            if !value.is_finite() {
                return Err(TrainError::Diverged {
                    epoch: epoch + 1,
                    step,
                    value,
                });
            }
            model = optimizer_step(&mut optim, lr, model, &parts.total);
            sum += value;
            count += 1;
            clips += batch.len();
            state.steps += 1;
            bar.inc(batch.len() as u64);
            bar.set_message(format!(
                "epoch {}/{} loss {:.4} lr {lr:.2e}",
                epoch + 1,
                t.epochs,
                sum / count as f64
            ));
        }
        let (val_loss, val_position) = validate(
            &model.valid(),
            &val_clips,
            &mut inputs,
            config,
            (&loss, &decoder),
            device,
        )?;
        let metrics = EpochMetrics {
            epoch: epoch + 1,
            train_loss: sum / count.max(1) as f64,
            val_loss,
            val_position,
            lr,
            clips,
            seconds: started.elapsed().as_secs_f64(),
        };
        tracing::info!(
            "epoch {}/{}: train loss {:.4}, val loss {:.4} (position {:.4}), lr {lr:.2e}, {:.1} s",
            metrics.epoch,
            t.epochs,
            metrics.train_loss,
            val_loss,
            val_position,
            metrics.seconds
        );
        state.epochs_done = epoch + 1;
        state.metrics.push(metrics);
        last = checkpoint::save_network(run, &model, &optim, &state, config)?;
        write_log(run, &state.metrics)?;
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

/// One optimizer step of `loss` on the network's own module (parameter paths as a lone network
/// has them, so optimizer states are what they always were).
fn optimizer_step(
    optim: &mut ModuleOptimizer,
    lr: f64,
    model: Network,
    loss: &Tensor<1>,
) -> Network {
    let grads = loss.backward();
    match model {
        Network::Rgb(m) => {
            let grads = GradientsParams::from_grads(grads, &m);
            Network::Rgb(optim.step(lr, m, grads))
        }
        Network::PointCloud(m) => {
            let grads = GradientsParams::from_grads(grads, &m);
            Network::PointCloud(optim.step(lr, m, grads))
        }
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
    if saved != *config {
        return Err(RuntimeError::Checkpoint {
            path: dir.to_path_buf(),
            message: "was trained with another config (only train.epochs and [data] may change on --resume)".into(),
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
