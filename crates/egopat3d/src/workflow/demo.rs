//! `egopat3d demo` and `demo --train`: synth `small` from a seed, the landmark cache filled from
//! its ground truth, the given presets trained at demo or CPU scale (a finished run of the same
//! config is kept and reused), tested and scored beside the Random baseline.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use egopat3d_data::{Cache, Dataset, Layout, SynthConfig, SynthPreset};
use egopat3d_eval::{EvalResult, evaluate_dir, run_random_baseline};

use anyhow::{Context, Result};
use egopat3d_runtime::checkpoint;
use egopat3d_runtime::config::{ConfigSources, ExperimentConfig, Select, resolve};

use super::table::{ScoredRun, train_and_score};

/// The split the demo scores.
pub const DEMO_SPLIT: &str = "annotest";

/// How far the demo trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemoScale {
    /// `--scale cpu` plus the `demo` overlay: a few minutes on 2 cores (`egopat3d demo`).
    Demo,
    /// `--scale cpu` alone (`egopat3d demo --train`).
    Cpu,
}

impl DemoScale {
    /// The shipped overlays of this scale.
    pub fn overlays(self) -> Vec<String> {
        match self {
            DemoScale::Demo => vec!["cpu".into(), "demo".into()],
            DemoScale::Cpu => vec!["cpu".into()],
        }
    }
}

/// What to run.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Seed of the synthetic set, the training runs and the Random baseline.
    pub seed: u64,
    /// Folder for the set, the caches, the runs and the result folders.
    pub root: PathBuf,
    /// Presets to train at CPU scale (the default preset alone for `demo --train`).
    pub presets: Vec<String>,
    /// Extra `--set` overrides applied to every preset.
    pub sets: Vec<String>,
    /// How far to train.
    pub scale: DemoScale,
    /// Draw progress bars.
    pub progress: bool,
}

/// A trained and scored run of the demo.
#[derive(Debug, Clone)]
pub struct DemoRun {
    /// The preset.
    pub preset: String,
    /// Its run folder (checkpoints, result folder).
    pub run: PathBuf,
    /// Its resolved config.
    pub config: ExperimentConfig,
}

/// What the demo produced.
#[derive(Debug)]
pub struct DemoOutcome {
    /// One scored row per preset, then the Random baseline's ("random").
    pub rows: Vec<EvalResult>,
    /// The trained runs, in the order of the rows.
    pub runs: Vec<DemoRun>,
    /// The synthetic set.
    pub dataset: Dataset,
    /// Its caches.
    pub cache: Cache,
    /// Its ground-truth sidecar (landmarks and the fingertip's path).
    pub landmarks: PathBuf,
}

/// The resolved demo- or CPU-scale config of `preset` for a synthetic set.
pub fn demo_config(
    preset: &str,
    (seed, scale): (u64, DemoScale),
    sets: &[String],
    intrinsics: egopat3d_data::Intrinsics,
) -> Result<ExperimentConfig> {
    let mut sources = ConfigSources {
        preset: Some(preset.to_string()),
        overlays: scale.overlays(),
        sets: vec!["hand.source=synthetic".into(), format!("train.seed={seed}")],
        ..Default::default()
    };
    sources.sets.extend(sets.iter().cloned());
    let mut config = resolve(&sources)?;
    config.post.intrinsics = Some(intrinsics);
    Ok(config)
}

/// Runs the demo: one scored row per preset, then the Random baseline's ("random").
pub fn run_demo(options: &DemoOptions, device: &Device) -> Result<DemoOutcome> {
    // Resolved before the synthetic set is written, so a bad preset or `--set` fails first; the
    // set's own intrinsics replace the placeholder once it exists.
    let scale = (options.seed, options.scale);
    let configs = options
        .presets
        .iter()
        .map(|p| {
            demo_config(
                p,
                scale,
                &options.sets,
                egopat3d_data::Intrinsics::KINECT_4K,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let set = egopat3d_data::synth::generate(&SynthConfig {
        preset: SynthPreset::Small,
        seed: options.seed,
        layout: Layout::V2,
        out_dir: options.root.join("synth"),
    })
    .context("writing the synthetic set")?;
    let cache = Cache::new(options.root.join("cache"));
    let dataset = Dataset::open(&set.source)?;
    cache.fill_landmarks_from_sidecar(&dataset, &set.landmarks, &dataset.splits())?;
    let (mut rows, mut runs) = (Vec::new(), Vec::new());
    for (preset, mut config) in options.presets.iter().zip(configs) {
        config.post.intrinsics = Some(set.intrinsics);
        let run = options.root.join(preset);
        if !same_config(&run, &config)? {
            std::fs::remove_dir_all(&run).or_else(ignore_missing(&run))?;
        }
        let target = ScoredRun {
            name: preset,
            run: &run,
            split: DEMO_SPLIT,
            progress: options.progress,
            shares: None,
        };
        rows.push(train_and_score(&config, target, &dataset, &cache, device)?);
        runs.push(DemoRun {
            preset: preset.clone(),
            run,
            config,
        });
    }
    let random = options.root.join("random");
    run_random_baseline(&dataset, DEMO_SPLIT, options.seed, &random, true)
        .context("the Random baseline")?;
    let mut row = evaluate_dir(&random).with_context(|| format!("scoring {}", random.display()))?;
    row.name = "random".into();
    rows.push(row);
    Ok(DemoOutcome {
        rows,
        runs,
        dataset,
        cache,
        landmarks: set.landmarks,
    })
}

/// Whether `run` holds a checkpoint trained with exactly `config` (then it is kept and reused).
fn same_config(run: &Path, config: &ExperimentConfig) -> Result<bool> {
    let Some(dir) = checkpoint::latest(run)? else {
        return Ok(false);
    };
    // a run from before train.select existed has no best epoch to test
    let selected = config.train.select == Select::Last || checkpoint::best(run).is_some();
    Ok(selected && checkpoint::saved_config(&dir).is_ok_and(|saved| saved == *config))
}

/// Treats "not found" as done when removing an old run.
fn ignore_missing(path: &Path) -> impl FnOnce(std::io::Error) -> Result<()> + '_ {
    move |e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Ok(())
        } else {
            Err(e).with_context(|| format!("removing the previous demo run {}", path.display()))
        }
    }
}
