//! `egopat3d train`, the config flags every model subcommand shares, and `demo --train`.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use egopat3d_data::{Cache, Dataset};
use egopat3d_train::config::{ConfigSources, ExperimentConfig, resolve};
use egopat3d_train::demo::{DemoOptions, run_demo};
use egopat3d_train::{TrainOptions, train};

use super::common::DatasetArgs;

/// How an experiment config is picked: preset, file, overlays, overrides.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// A shipped preset by its Table I name (egopat3dv2, convnext_only, post+hand, ...).
    #[arg(long)]
    pub preset: Option<String>,
    /// A TOML config file (may `extends = "preset"`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config key, dotted (e.g. `--set input.normalize=none`); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// A shipped scale overlay (`cpu`: reduced size, width, bins and epochs for this CPU).
    #[arg(long)]
    pub scale: Option<String>,
    /// Print the resolved config as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

impl ConfigArgs {
    /// With `--print-config`: prints the resolved config and returns true (the command ends there).
    pub fn print_if_asked(&self, config: &ExperimentConfig) -> bool {
        if self.print_config {
            print!("{}", config.to_toml());
        }
        self.print_config
    }

    /// The layers these flags name.
    pub fn sources(&self) -> ConfigSources {
        ConfigSources {
            preset: self.preset.clone(),
            file: self.config.clone(),
            overlays: self.scale.iter().cloned().collect(),
            sets: self.sets.clone(),
        }
    }

    /// The resolved config, with the dataset flags (if any) written into `[data]`.
    pub fn resolve(&self, dataset: &DatasetArgs) -> anyhow::Result<ExperimentConfig> {
        let mut config = resolve(&self.sources())?;
        if let Some(source) = dataset.source() {
            config.data.set_source(source);
        }
        Ok(config)
    }
}

/// The dataset a config names, opened, and its cache (`data.cache_dir`, else the default root).
pub fn open_data(config: &ExperimentConfig) -> anyhow::Result<(Dataset, Cache)> {
    let source = config.data.source().context(
        "no dataset given: pass --data FILE (v1) or --rgb FILE --annotations FILE (v2), or set data.* in the config",
    )?;
    let dataset = Dataset::open(&source)?;
    let cache = Cache::new(
        config
            .data
            .cache_dir
            .clone()
            .unwrap_or_else(Cache::default_root),
    );
    Ok((dataset, cache))
}

/// Flags of `egopat3d train`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Run folder: resolved config, metrics.jsonl, checkpoints/.
    #[arg(long, required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    /// Continue from the newest checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
}

/// Runs `egopat3d train`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.config.resolve(&args.dataset)?;
    if args.config.print_if_asked(&config) {
        return Ok(());
    }
    let out = args.out.context("--out is required")?;
    let (dataset, cache) = open_data(&config)?;
    let options = TrainOptions {
        out: out.clone(),
        resume: args.resume,
        progress: true,
    };
    let run = train(&config, &dataset, &cache, &options, &Device::default())?;
    if let Some(last) = run.metrics.last() {
        println!(
            "trained {} epochs: train loss {:.4}, val loss {:.4}; checkpoint {}",
            last.epoch,
            last.train_loss,
            last.val_loss,
            run.checkpoint.display()
        );
    }
    Ok(())
}

/// `egopat3d demo --train`: synth `small` from `seed`, train the default preset at CPU scale,
/// test, and score it beside the Random baseline; a table, or JSON lines with `json`.
pub fn demo_train(seed: u64, json: bool, root: PathBuf) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let options = DemoOptions {
        seed,
        root,
        presets: vec![egopat3d_train::config::presets::DEFAULT.to_string()],
        sets: Vec::new(),
        progress: !json,
    };
    let rows = run_demo(&options, &Device::default())?;
    if json {
        print!("{}", egopat3d_eval::json_lines(&rows));
    } else {
        print!("{}", egopat3d_eval::markdown_table(&rows));
        println!(
            "(demo --train took {:.0} s; runs in {})",
            started.elapsed().as_secs_f64(),
            options.root.display()
        );
    }
    Ok(())
}
