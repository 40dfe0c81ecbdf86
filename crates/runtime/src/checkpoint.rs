//! Checkpoints: one folder per finished epoch, `checkpoints/epoch-NNN/` holding the model
//! (`model.bpk`, with BatchNorm statistics and parameter ids), the optimizer state
//! (`optimizer.bpk`), the training state (`state.json`: epochs done, metrics so far) and the
//! resolved config. A folder is written under a temp name and renamed into place, so a folder
//! with the final name is always complete; older epochs are removed after the rename. With
//! `train.select = "val_loss"` the epoch with the lowest validation loss so far is also kept, as
//! `checkpoints/best/` (model, state and config, no optimizer): the checkpoint a run folder stands
//! for in `test`, `predict` and `serve`.
//!
//! Learning-rate schedule and every random draw are functions of (seed, epoch, step), so these
//! files are all a run needs to continue bit-identically.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::prelude::Device;
use burn::store::{BurnpackStore, ModuleSnapshot};
use egopat3d_model::network::Network;
use serde::{Deserialize, Serialize};

use crate::config::ExperimentConfig;
use crate::error::{Result, RuntimeError, io};
use crate::metrics::EpochMetrics;

/// The model file inside a checkpoint folder.
pub const MODEL_FILE: &str = "model.bpk";
/// The optimizer file inside a checkpoint folder.
pub const OPTIMIZER_FILE: &str = "optimizer.bpk";
/// The training-state file inside a checkpoint folder.
pub const STATE_FILE: &str = "state.json";
/// Sub-folder of a run holding its checkpoints.
pub const CHECKPOINTS: &str = "checkpoints";
/// Sub-folder of `checkpoints/` holding the epoch of lowest validation loss.
pub const BEST: &str = "best";

/// What a checkpoint records beside the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs finished (the next epoch to run, 0-based).
    pub epochs_done: usize,
    /// Optimizer steps taken.
    pub steps: usize,
    /// The run's seed.
    pub seed: u64,
    /// The metrics of every finished epoch.
    pub metrics: Vec<EpochMetrics>,
}

/// The folder of epoch `epoch`'s checkpoint (1-based) in run folder `run`.
pub fn epoch_dir(run: &Path, epoch: usize) -> PathBuf {
    run.join(CHECKPOINTS).join(format!("epoch-{epoch:03}"))
}

/// The folder of the best epoch's checkpoint in run folder `run`.
pub fn best_dir(run: &Path) -> PathBuf {
    run.join(CHECKPOINTS).join(BEST)
}

/// The best epoch's checkpoint folder of a run, if one was kept (`train.select = "val_loss"`).
pub fn best(run: &Path) -> Option<PathBuf> {
    let dir = best_dir(run);
    dir.join(MODEL_FILE).is_file().then_some(dir)
}

/// The newest complete checkpoint folder of a run, if any.
pub fn latest(run: &Path) -> Result<Option<PathBuf>> {
    let dir = run.join(CHECKPOINTS);
    if !dir.is_dir() {
        return Ok(None);
    }
    let mut best: Option<(usize, PathBuf)> = None;
    for entry in std::fs::read_dir(&dir).map_err(io(&dir, "listing checkpoints"))? {
        let entry = entry.map_err(io(&dir, "listing checkpoints"))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(n) = name
            .strip_prefix("epoch-")
            .and_then(|n| n.parse::<usize>().ok())
            && best.as_ref().is_none_or(|(b, _)| n > *b)
        {
            best = Some((n, entry.path()));
        }
    }
    Ok(best.map(|(_, p)| p))
}

/// A checkpoint folder given on the command line: the folder itself, its `model.bpk`, or a run
/// folder (its newest checkpoint).
pub fn locate(path: &Path) -> Result<PathBuf> {
    let bad = |message: &str| RuntimeError::Checkpoint {
        path: path.to_path_buf(),
        message: message.to_string(),
    };
    if path.is_file() {
        return path
            .parent()
            .map(Path::to_path_buf)
            .ok_or_else(|| bad("has no parent folder"));
    }
    if path.join(MODEL_FILE).is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.exists() {
        return Err(bad("does not exist"));
    }
    if let Some(best) = best(path) {
        let epoch = read_state(&best).map_or_else(|_| "?".into(), |s| s.epochs_done.to_string());
        tracing::info!(
            "checkpoint: {} (epoch {epoch}, the lowest validation loss; pass an epoch's folder \
             for another)",
            best.display()
        );
        return Ok(best);
    }
    let newest = latest(path)?;
    if let Ok(config) = ExperimentConfig::load(&path.join(crate::config::SAVED_CONFIG))
        && config.train.select == crate::config::Select::ValLoss
        && newest.is_some()
    {
        tracing::warn!(
            "{}: no best epoch kept (trained before train.select existed, or with no \
             validation clips): using the last epoch",
            path.display()
        );
    }
    newest.ok_or_else(|| {
        bad("is neither a checkpoint folder (with model.bpk) nor a run folder with checkpoints/")
    })
}

/// Writes epoch `state.epochs_done`'s checkpoint atomically and removes older ones.
pub fn save<M: Module>(
    run: &Path,
    model: &M,
    optimizer: &ModuleOptimizer,
    state: &TrainState,
    config: &ExperimentConfig,
) -> Result<PathBuf> {
    let target = epoch_dir(run, state.epochs_done);
    write_folder(&target, model, Some(optimizer), state, config)?;
    for epoch in 1..state.epochs_done {
        let old = epoch_dir(run, epoch);
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io(&old, "removing an older checkpoint"))?;
        }
    }
    Ok(target)
}

/// Writes the model of epoch `state.epochs_done` atomically as the run's best checkpoint
/// (replacing the one before).
pub fn save_best<M: Module>(
    run: &Path,
    model: &M,
    state: &TrainState,
    config: &ExperimentConfig,
) -> Result<PathBuf> {
    let target = best_dir(run);
    write_folder(&target, model, None, state, config)?;
    Ok(target)
}

/// Writes a checkpoint folder under a temp name and renames it over `target`.
fn write_folder<M: Module>(
    target: &Path,
    model: &M,
    optimizer: Option<&ModuleOptimizer>,
    state: &TrainState,
    config: &ExperimentConfig,
) -> Result<()> {
    let tmp = egopat3d_data::atomic::temp_path(target);
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp, "removing a stale temp checkpoint"))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp, "creating a checkpoint folder"))?;
    let written = (|| {
        let mut store = BurnpackStore::from_file(tmp.join(MODEL_FILE)).overwrite(true);
        model
            .save_into(&mut store)
            .map_err(|e| RuntimeError::Checkpoint {
                path: tmp.join(MODEL_FILE),
                message: format!("writing the model: {e}"),
            })?;
        if let Some(optimizer) = optimizer {
            optimizer
                .save(tmp.join(OPTIMIZER_FILE))
                .map_err(|e| RuntimeError::Checkpoint {
                    path: tmp.join(OPTIMIZER_FILE),
                    message: format!("writing the optimizer state: {e}"),
                })?;
        }
        let json = serde_json::to_vec_pretty(state).map_err(|e| RuntimeError::Checkpoint {
            path: tmp.join(STATE_FILE),
            message: e.to_string(),
        })?;
        std::fs::write(tmp.join(STATE_FILE), json).map_err(io(tmp.join(STATE_FILE), "writing"))?;
        config.save_beside(&tmp)?;
        if target.exists() {
            std::fs::remove_dir_all(target).map_err(io(target, "replacing a checkpoint"))?;
        }
        std::fs::rename(&tmp, target).map_err(io(target, "renaming the checkpoint into place"))
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    Ok(())
}

/// Whether `path` is a PyTorch or safetensors weights file (e.g. the authors' checkpoint) rather
/// than one of our checkpoint folders.
pub fn is_torch_file(path: &Path) -> bool {
    path.is_file()
        && matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("pth" | "pt" | "safetensors")
        )
}

/// The network of `config` with the weights at `path`: one of our checkpoints (a checkpoint
/// folder, its model.bpk or a run folder) or the authors' `.pth` / `.safetensors` state dict.
pub fn load_network(
    path: &Path,
    config: &ExperimentConfig,
    device: &Device,
) -> Result<egopat3d_model::model::Egopat3dNet> {
    if is_torch_file(path) {
        let model = crate::model_config::model_config(config)?;
        let head = crate::model_config::head_config(config);
        return egopat3d_model::weights::load_authors_checkpoint(path, &model, &head, device)
            .map_err(|e| RuntimeError::Checkpoint {
                path: path.to_path_buf(),
                message: e.to_string(),
            });
    }
    load_model(
        &locate(path)?,
        crate::model_config::init_model(config, device)?,
    )
}

/// Saves a [`Network`] as [`save`] saves its module alone (no variant prefix on the keys, so an
/// RGB checkpoint is what it always was).
pub fn save_network(
    run: &Path,
    model: &Network,
    optimizer: &ModuleOptimizer,
    state: &TrainState,
    config: &ExperimentConfig,
) -> Result<PathBuf> {
    match model {
        Network::Rgb(m) => save(run, m, optimizer, state, config),
        Network::PointCloud(m) => save(run, m, optimizer, state, config),
    }
}

/// Saves a [`Network`] as [`save_best`] does, its module alone as [`save_network`] does.
pub fn save_best_network(
    run: &Path,
    model: &Network,
    state: &TrainState,
    config: &ExperimentConfig,
) -> Result<PathBuf> {
    match model {
        Network::Rgb(m) => save_best(run, m, state, config),
        Network::PointCloud(m) => save_best(run, m, state, config),
    }
}

/// Loads a checkpoint's weights into a [`Network`] of the same config (see [`save_network`]).
pub fn load_network_weights(dir: &Path, model: Network) -> Result<Network> {
    Ok(match model {
        Network::Rgb(m) => Network::Rgb(load_model(dir, m)?),
        Network::PointCloud(m) => Network::PointCloud(load_model(dir, m)?),
    })
}

/// The network `model.network` names, from `path` as [`load_network`] takes it (for the
/// point-cloud rows, the authors' `.pth` of `Baseline` too).
pub fn load_any_network(
    path: &Path,
    config: &ExperimentConfig,
    device: &Device,
) -> Result<Network> {
    match config.model.network {
        crate::config::Network::Rgb | crate::config::Network::Full => {
            Ok(Network::Rgb(load_network(path, config, device)?))
        }
        crate::config::Network::PointCloud if is_torch_file(path) => {
            let model = crate::model_config::pointcloud_model_config(config);
            let head = crate::model_config::head_config(config);
            egopat3d_model::weights::load_authors_pointcloud_checkpoint(path, &model, &head, device)
                .map(Network::PointCloud)
                .map_err(|e| RuntimeError::Checkpoint {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                })
        }
        crate::config::Network::PointCloud => load_network_weights(
            &locate(path)?,
            crate::model_config::init_network(config, device)?,
        ),
    }
}

/// Loads a checkpoint's model weights into `model` (built from the same config).
pub fn load_model<M: Module>(dir: &Path, mut model: M) -> Result<M> {
    let file = dir.join(MODEL_FILE);
    if !file.is_file() {
        return Err(RuntimeError::Checkpoint {
            path: file,
            message: "missing".into(),
        });
    }
    let mut store = BurnpackStore::from_file(&file);
    model
        .load_from(&mut store)
        .map_err(|e| RuntimeError::Checkpoint {
            path: file.clone(),
            message: format!(
                "does not fit the model of this config (was it trained with another? without \
                 --preset, --config or --set the checkpoint's own config.toml is used): {}",
                shorten(&e.to_string())
            ),
        })?;
    Ok(model)
}

/// A load error cut to its first lines and a count of the tensors that differ: a config of
/// another size names every tensor of the model.
fn shorten(error: &str) -> String {
    const KEEP: usize = 400;
    if error.len() <= KEEP {
        return error.to_string();
    }
    let cut = (0..=KEEP)
        .rev()
        .find(|&i| error.is_char_boundary(i))
        .unwrap_or(0);
    format!(
        "{}... ({} tensors differ in shape, {} in all)",
        &error[..cut],
        error.matches("ShapeMismatch").count(),
        error.matches("path:").count()
    )
}

/// Loads a checkpoint's optimizer state and training state.
pub fn load_training(
    dir: &Path,
    optimizer: ModuleOptimizer,
) -> Result<(ModuleOptimizer, TrainState)> {
    let file = dir.join(OPTIMIZER_FILE);
    let optimizer = optimizer
        .load(&file)
        .map_err(|e| RuntimeError::Checkpoint {
            path: file.clone(),
            message: format!("reading the optimizer state: {e}"),
        })?;
    Ok((optimizer, read_state(dir)?))
}

/// Reads a checkpoint folder's training state.
pub fn read_state(dir: &Path) -> Result<TrainState> {
    let file = dir.join(STATE_FILE);
    let text = std::fs::read(&file).map_err(io(&file, "reading the training state"))?;
    serde_json::from_slice(&text).map_err(|e| RuntimeError::Checkpoint {
        path: file,
        message: format!("not a training state: {e}"),
    })
}

/// The config saved in a checkpoint folder.
pub fn saved_config(dir: &Path) -> Result<ExperimentConfig> {
    Ok(ExperimentConfig::load(
        &dir.join(crate::config::SAVED_CONFIG),
    )?)
}
