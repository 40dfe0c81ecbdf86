//! `egopat3d demo`: the README's main job. With no dataset: synth `small` -> landmark cache from
//! its ground truth -> the default preset trained at demo scale (about 3 minutes on 2 cores, the
//! run kept for the next time) -> tested and scored beside Random in the paper's 10-stage table
//! and plot -> one test clip streamed through the online predictor, drawn as a picture strip.
//! `--baseline`: synth `tiny` -> caches -> the Random baseline alone on its three test splits;
//! with a dataset (`--data` or `--rgb --annotations`) the Random baseline on its test splits.
//! `--train`: the default preset at full CPU scale (longer) beside Random.
//! `--hri`: every test clip streamed through the online predictor (the `--checkpoint` given, else
//! the `--train` model, kept for the next run) into the simulated UR10e in both of the paper's
//! settings; a table (or JSON) per setting and a picture of each.

use std::path::{Path, PathBuf};

use anyhow::Context;
use egopat3d_data::{Cache, DEFAULT_FRAME_SIZE, Dataset, Layout, SynthConfig, SynthPreset};

use super::common::{DatasetArgs, DeviceArgs};
use crate::workflow::demo::DemoScale;
use egopat3d_eval::{
    EvalResult, evaluate_dir, json_lines, markdown_table, run_random_baseline, write_reports,
};

/// Splits the plain demo scores the baseline on.
const DEMO_SPLITS: [&str; 3] = ["annotest", "annotest_unseen", "annotest_unseen_v1"];

/// Flags of `egopat3d demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Train the default preset at full CPU scale (`--scale cpu`, 15 epochs) on synth `small`,
    /// test it and score it beside Random.
    #[arg(long, conflicts_with = "baseline")]
    pub train: bool,
    /// The Random baseline alone (synth `tiny`, or the given dataset), no training.
    #[arg(long)]
    pub baseline: bool,
    /// The robot demo: test clips -> the online predictor -> the simulated UR10e, avoid and
    /// reach.
    #[arg(long, conflicts_with = "baseline")]
    pub hri: bool,
    /// With --hri: the model to stream (a run folder or checkpoint) instead of training one.
    #[arg(long, value_name = "PATH", requires = "hri")]
    pub checkpoint: Option<PathBuf>,
    /// With --hri --checkpoint: the synthetic set the clips come from.
    #[arg(long, value_enum, default_value = "small", requires = "checkpoint")]
    pub synth: SynthArg,
    /// With --hri: where each clip's TCP starts, as a fraction of r straight above its true target
    /// (inside the ball, so every clip calls for a retreat).
    #[arg(long, value_name = "F", default_value_t = crate::workflow::hri::START_FRACTION, requires = "hri")]
    pub start_fraction: f64,
    /// With --hri: the live view and the recording of the streamed clips.
    #[command(flatten)]
    pub view: super::common::ViewArgs,
    /// Config overrides (`key=value`, as `train --set`) laid on the demo's preset and scale, e.g.
    /// `--set train.epochs=30`; the runs trained are kept only while these stay the same.
    #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with_all = ["baseline", "hri"])]
    pub sets: Vec<String>,
    /// Seed of the synthetic set, the training run and the Random baseline.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object per method (as `eval --json`) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Layout the synthetic set is written in.
    #[arg(long, value_enum, default_value = "v2")]
    pub layout: LayoutArg,
    /// Folder for the synthetic set, the caches, the runs, the result folders and the reports
    /// (default runs/demo/seed-N, runs/demo-baseline/seed-N with --baseline, or
    /// runs/demo-train/seed-N with --train).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// A released dataset to run on instead of the built-in synthetic one.
    #[command(flatten)]
    pub dataset: DatasetArgs,
}

/// `--layout` values.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum LayoutArg {
    /// EgoPAT3D: one HDF5 file.
    V1,
    /// EgoPAT3Dv2: RGB file + annotation file.
    V2,
}

/// `--synth` values.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum SynthArg {
    /// A few recordings (seconds to write).
    Tiny,
    /// The demo's set.
    Small,
}

/// Runs `egopat3d demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !args.hri && (args.view.foxglove.is_some() || args.view.record.is_some()) {
        anyhow::bail!("--foxglove and --record go with --hri (or with predict and serve)");
    }
    if args.hri {
        anyhow::ensure!(
            args.dataset.source().is_none(),
            "demo --hri runs on its synthetic set (the hand's true path comes from its ground truth)"
        );
        return super::robot::demo_hri(&args);
    }
    let trains = !args.baseline && args.dataset.source().is_none();
    if trains {
        let (folder, scale) = if args.train {
            ("runs/demo-train", DemoScale::Cpu)
        } else {
            ("runs/demo", DemoScale::Demo)
        };
        let root = args
            .out
            .unwrap_or_else(|| PathBuf::from(folder).join(format!("seed-{}", args.seed)));
        let device = args.device.choose()?;
        return super::train::demo_train(
            (args.seed, args.json),
            root,
            (scale, &args.sets),
            &device,
        );
    }
    if !args.sets.is_empty() {
        anyhow::bail!("demo --set applies to the demo's training run; a dataset demo trains none");
    }
    if args.train {
        anyhow::bail!(
            "demo --train runs on its own synthetic set; train on a dataset with `egopat3d train`"
        );
    }
    let root = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/demo-baseline").join(format!("seed-{}", args.seed)));
    let (results, what) = match args.dataset.source() {
        Some(source) => (
            dataset_demo(&Dataset::open(&source)?, args.seed, &root)?,
            "the given dataset",
        ),
        None => (synthetic_demo(&args, &root)?, "synthetic `tiny`"),
    };
    let files = write_reports(&results, &root).context("writing the demo's reports")?;
    if args.json {
        print!("{}", json_lines(&results));
    } else {
        println!(
            "Random baseline on {what} (seed {}), prediction error in cm:\n",
            args.seed
        );
        print!("{}", markdown_table(&results));
        println!(
            "\ntable: {}\nplot:  {}\nCSV:   {}",
            files.json.display(),
            files.png.display(),
            files.csv.display()
        );
    }
    Ok(())
}

/// Synth `tiny`, both caches filled, the Random baseline on each demo split, scored.
fn synthetic_demo(args: &Args, root: &Path) -> anyhow::Result<Vec<EvalResult>> {
    let layout = match args.layout {
        LayoutArg::V1 => Layout::V1,
        LayoutArg::V2 => Layout::V2,
    };
    let set = egopat3d_data::synth::generate(&SynthConfig {
        preset: SynthPreset::Tiny,
        seed: args.seed,
        layout,
        out_dir: root.join("synth"),
    })
    .context("writing the synthetic set")?;
    let dataset = Dataset::open(&set.source)?;
    let cache = Cache::new(root.join("cache"));
    let fill = cache.fill_landmarks_from_sidecar(&dataset, &set.landmarks, &dataset.splits())?;
    tracing::info!(
        "landmark cache: {} recordings from the synthetic ground truth",
        fill.recordings_written + fill.recordings_cached
    );
    let mut clips = Vec::new();
    for split in dataset.splits() {
        clips.extend(dataset.clips(&split)?.clips);
    }
    cache.fill_frames(&dataset, &clips, DEFAULT_FRAME_SIZE)?;
    tracing::info!(
        "frame cache: {} clips' recordings at {DEFAULT_FRAME_SIZE}x{DEFAULT_FRAME_SIZE}",
        clips.len()
    );
    dataset_demo(&dataset, args.seed, root)
}

/// The Random baseline on each demo split the dataset has, scored.
fn dataset_demo(dataset: &Dataset, seed: u64, root: &Path) -> anyhow::Result<Vec<EvalResult>> {
    let splits = dataset.splits();
    let mut results = Vec::new();
    for split in DEMO_SPLITS
        .iter()
        .filter(|s| splits.iter().any(|have| have == *s))
    {
        let dir = root.join("results").join(format!("random_{split}"));
        run_random_baseline(dataset, split, seed, &dir, true)
            .with_context(|| format!("Random baseline on {split}"))?;
        let mut result =
            evaluate_dir(&dir).with_context(|| format!("scoring {}", dir.display()))?;
        result.name = format!("random ({split})");
        results.push(result);
    }
    if results.is_empty() {
        anyhow::bail!("the dataset has none of the test splits {DEMO_SPLITS:?}");
    }
    Ok(results)
}
