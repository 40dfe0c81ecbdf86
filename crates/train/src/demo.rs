//! `egopat3d demo --train`: synth `small` from a seed, the landmark cache filled from its ground
//! truth, the given presets trained at CPU scale, tested and scored beside the Random baseline.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use egopat3d_data::{Cache, Dataset, Layout, SynthConfig, SynthPreset};
use egopat3d_eval::{EvalResult, evaluate_dir, run_random_baseline};

use crate::config::{ConfigSources, ExperimentConfig, IntrinsicsSection, resolve};
use crate::error::{Result, TrainError};
use crate::synthetic::fill_landmark_cache;
use crate::table::{ScoredRun, train_and_score};

/// The split the demo scores.
pub const DEMO_SPLIT: &str = "annotest";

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
    /// Draw progress bars.
    pub progress: bool,
}

/// The resolved CPU-scale config of `preset` for a synthetic set.
pub fn demo_config(
    preset: &str,
    seed: u64,
    sets: &[String],
    intrinsics: IntrinsicsSection,
) -> Result<ExperimentConfig> {
    let mut sources = ConfigSources {
        preset: Some(preset.to_string()),
        overlays: vec!["cpu".into()],
        sets: vec!["hand.source=synthetic".into(), format!("train.seed={seed}")],
        ..Default::default()
    };
    sources.sets.extend(sets.iter().cloned());
    let mut config = resolve(&sources)?;
    config.post.intrinsics = Some(intrinsics);
    Ok(config)
}

/// Runs the demo; returns one scored row per preset, then the Random baseline's ("random").
pub fn run_demo(options: &DemoOptions, device: &Device) -> Result<Vec<EvalResult>> {
    let set = egopat3d_data::synth::generate(&SynthConfig {
        preset: SynthPreset::Small,
        seed: options.seed,
        layout: Layout::V2,
        out_dir: options.root.join("synth"),
    })
    .map_err(|e| TrainError::Synth(e.to_string()))?;
    let cache = Cache::new(options.root.join("cache"));
    fill_landmark_cache(&set, &cache)?;
    let dataset = Dataset::open(&set.source)?;
    let intrinsics = IntrinsicsSection::from(set.intrinsics);
    let mut rows = Vec::new();
    for preset in &options.presets {
        let config = demo_config(preset, options.seed, &options.sets, intrinsics)?;
        let run = options.root.join(preset);
        std::fs::remove_dir_all(&run).or_else(ignore_missing(&run))?;
        let target = ScoredRun {
            name: preset,
            run: &run,
            split: DEMO_SPLIT,
            progress: options.progress,
        };
        rows.push(train_and_score(&config, target, &dataset, &cache, device)?);
    }
    let random = options.root.join("random");
    run_random_baseline(&dataset, DEMO_SPLIT, options.seed, &random, true)
        .map_err(|e| TrainError::Eval(e.to_string()))?;
    let mut row = evaluate_dir(&random).map_err(|e| TrainError::Eval(e.to_string()))?;
    row.name = "random".into();
    rows.push(row);
    Ok(rows)
}

/// Treats "not found" as done when removing an old run.
fn ignore_missing(path: &Path) -> impl FnOnce(std::io::Error) -> Result<()> + '_ {
    move |e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Ok(())
        } else {
            Err(TrainError::Io {
                path: path.to_path_buf(),
                action: "removing the previous demo run",
                source: e,
            })
        }
    }
}
