//! `egopat3d demo`: the README's main job. With no dataset: synth `tiny` -> frame and landmark
//! caches -> Random baseline -> the paper's 10-stage table and its plot; with a dataset
//! (`--data` or `--rgb --annotations`) the Random baseline on its test splits, scored. With
//! `--train`, synth `small` and the default preset trained at CPU scale beside Random.

use std::path::{Path, PathBuf};

use anyhow::Context;
use egopat3d_data::{Cache, DEFAULT_FRAME_SIZE, Dataset, Layout, SynthConfig, SynthPreset};

use super::common::DatasetArgs;
use egopat3d_eval::{
    EvalResult, evaluate_dir, json_lines, markdown_table, run_random_baseline, write_reports,
};

/// Splits the plain demo scores the baseline on.
const DEMO_SPLITS: [&str; 3] = ["annotest", "annotest_unseen", "annotest_unseen_v1"];

/// Flags of `egopat3d demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Train the default preset at CPU scale on synth `small`, test it and score it beside Random.
    #[arg(long)]
    pub train: bool,
    /// Seed of the synthetic set, the training run and the Random baseline.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object per method (as `eval --json`) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Layout the synthetic set is written in.
    #[arg(long, value_enum, default_value = "v2")]
    pub layout: LayoutArg,
    /// Folder for the synthetic set, the caches, the result folders and the reports
    /// (default runs/demo/seed-N, or runs/demo-train/seed-N with --train).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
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

/// Runs `egopat3d demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.train {
        if args.dataset.source().is_some() {
            anyhow::bail!(
                "demo --train runs on its own synthetic set; train on a dataset with `egopat3d train`"
            );
        }
        let root = args.out.unwrap_or_else(|| {
            PathBuf::from("runs/demo-train").join(format!("seed-{}", args.seed))
        });
        return super::train::demo_train(args.seed, args.json, root);
    }
    let root = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/demo").join(format!("seed-{}", args.seed)));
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
    let recordings = egopat3d_train::synthetic::fill_landmark_cache(&set, &cache)?;
    tracing::info!("landmark cache: {recordings} recordings from the synthetic ground truth");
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
