//! Table I runs: train (or reuse a finished run) and test each config for each seed, score
//! each result folder with the paper's protocol, and average the rows over seeds.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use egopat3d_data::{Cache, Dataset};
use egopat3d_eval::{EvalResult, RANDOM_ROW, SeededRow, evaluate_dir, run_random_baseline};

use anyhow::{Context, Result};
use egopat3d_runtime::checkpoint;
use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::optimizer::optimizer;
use egopat3d_train::{TestOptions, TrainOptions, test, train};

/// One row of the table: a name and its config (seed taken from the run, not the config).
#[derive(Debug, Clone)]
pub struct TableEntry {
    /// Row name (preset name or config file stem).
    pub name: String,
    /// The resolved config.
    pub config: ExperimentConfig,
}

/// Where the runs go and what is tested.
#[derive(Debug, Clone)]
pub struct TableOptions {
    /// Root folder: `{root}/{name}/seed-{seed}/` per run.
    pub root: PathBuf,
    /// Seeds, each a separate training run.
    pub seeds: Vec<u64>,
    /// Split every run is tested on.
    pub split: String,
    /// Draw progress bars.
    pub progress: bool,
}

/// The run folder of one (entry, seed).
pub fn run_dir(root: &Path, name: &str, seed: u64) -> PathBuf {
    root.join(name.replace(['/', '\\'], "_"))
        .join(format!("seed-{seed}"))
}

/// One run to train (or reuse), test and score.
#[derive(Debug, Clone, Copy)]
pub struct ScoredRun<'a> {
    /// Row name given to the score.
    pub name: &'a str,
    /// Run folder.
    pub run: &'a Path,
    /// Split tested.
    pub split: &'a str,
    /// Draw progress bars.
    pub progress: bool,
    /// A finished run of a config that trains alike, tested instead of training this one.
    pub shares: Option<&'a Path>,
}

/// Trains unless a finished checkpoint exists (an unfinished one is resumed) or the run
/// shares another's weights, tests into `{run}/test-{split}`, scores.
pub fn train_and_score(
    config: &ExperimentConfig,
    target: ScoredRun,
    dataset: &Dataset,
    cache: &Cache,
    device: &Device,
) -> Result<EvalResult> {
    let ScoredRun {
        name,
        run,
        split,
        progress,
        shares,
    } = target;
    let weights = match shares {
        Some(twin) => {
            tracing::info!(
                "{name}: trains as the run in {} (it differs only in post-processing or \
                 inference); testing that run",
                twin.display()
            );
            twin
        }
        None => {
            train_unless_finished(config, name, run, dataset, cache, progress, device)?;
            run
        }
    };
    let out = run.join(format!("test-{split}"));
    let options = TestOptions {
        checkpoint: weights.to_path_buf(),
        split: split.to_string(),
        out: out.clone(),
        no_post: false,
        overwrite: true,
        progress,
        ..Default::default()
    };
    let tested = test(config, dataset, cache, &options, device)?;
    tracing::info!(
        "{name}: tested {} clips, {:.1} frames/s",
        tested.clips,
        tested.frames_per_second
    );
    let mut result = evaluate_dir(&out).with_context(|| format!("scoring {}", out.display()))?;
    result.name = name.to_string();
    Ok(result)
}

/// Trains `config` into `run` unless a finished checkpoint is there (an unfinished one is
/// resumed).
fn train_unless_finished(
    config: &ExperimentConfig,
    name: &str,
    run: &Path,
    dataset: &Dataset,
    cache: &Cache,
    progress: bool,
    device: &Device,
) -> Result<()> {
    let finished = match checkpoint::latest(run)? {
        Some(dir) => {
            let (_, state) = checkpoint::load_training(&dir, optimizer(config))?;
            state.epochs_done >= config.train.epochs
        }
        None => false,
    };
    if finished {
        tracing::info!("{name}: reusing the finished run in {}", run.display());
    } else {
        let options = TrainOptions {
            out: run.to_path_buf(),
            resume: true,
            progress,
            ..Default::default()
        };
        train(config, dataset, cache, &options, device)?;
    }
    Ok(())
}

/// Every entry for every seed; one row per entry, then the Random baseline's (`random`, over the
/// same seeds), as Table I lists it. A row that trains as an earlier one
/// (it differs only in post-processing or inference, as Hand+L^Hand+L^Time from EgoPAT3Dv2)
/// and has no run of its own tests that row's run instead of training the same weights again.
pub fn run_table(
    entries: &[TableEntry],
    options: &TableOptions,
    dataset: &Dataset,
    cache: &Cache,
    device: &Device,
) -> Result<Vec<SeededRow>> {
    let mut rows = Vec::new();
    let mut trained: Vec<(ExperimentConfig, PathBuf)> = Vec::new();
    for entry in entries {
        let mut per_seed = Vec::new();
        for &seed in &options.seeds {
            let mut config = entry.config.clone();
            config.train.seed = seed;
            let run = run_dir(&options.root, &entry.name, seed);
            let shares = match checkpoint::latest(&run)? {
                Some(_) => None,
                None => trained
                    .iter()
                    .find(|(other, _)| other.trains_like(&config))
                    .map(|(_, twin)| twin.clone()),
            };
            let target = ScoredRun {
                name: &entry.name,
                run: &run,
                split: &options.split,
                progress: options.progress,
                shares: shares.as_deref(),
            };
            let scored = train_and_score(&config, target, dataset, cache, device)?;
            per_seed.push((seed, scored));
            if shares.is_none() {
                trained.push((config, run));
            }
        }
        rows.push(SeededRow {
            name: entry.name.clone(),
            seeds: per_seed,
        });
    }
    let mut random = Vec::new();
    for &seed in &options.seeds {
        let dir = run_dir(&options.root, RANDOM_ROW, seed);
        run_random_baseline(dataset, &options.split, seed, &dir, true)
            .with_context(|| format!("the Random baseline in {}", dir.display()))?;
        let scored = evaluate_dir(&dir).with_context(|| format!("scoring {}", dir.display()))?;
        random.push((seed, scored));
    }
    rows.push(SeededRow {
        name: RANDOM_ROW.to_string(),
        seeds: random,
    });
    Ok(rows)
}
