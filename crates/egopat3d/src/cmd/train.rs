//! `egopat3d train`, the config flags every model subcommand shares, and `demo --train`.

use std::path::PathBuf;
use std::sync::Arc;

use crate::workflow::demo::{DEMO_SPLIT, DemoOptions, DemoScale, run_demo};
use crate::workflow::strip::stream_clip_strip;
use anyhow::Context;
use burn::tensor::Device;
use egopat3d_data::{Cache, Dataset};
use egopat3d_runtime::config::{ConfigSources, ExperimentConfig, resolve};
use egopat3d_runtime::world::World;
use egopat3d_train::{TrainOptions, train};

use super::common::{DatasetArgs, DeviceArgs, in_world};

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

    /// The config a checkpoint runs with: the one saved beside it, with `--set` laid on it,
    /// unless `--preset`, `--config` or `--scale` name another (the authors' .pth carries none:
    /// it takes the given or default preset); `dataset`, when given, replaces the saved data
    /// source.
    pub fn for_checkpoint(
        &self,
        dataset: &DatasetArgs,
        checkpoint: &std::path::Path,
    ) -> anyhow::Result<ExperimentConfig> {
        let custom = self.preset.is_some() || self.config.is_some() || self.scale.is_some();
        if custom || egopat3d_runtime::checkpoint::is_torch_file(checkpoint) {
            return self.resolve(dataset);
        }
        let dir = egopat3d_runtime::checkpoint::locate(checkpoint)?;
        let mut saved = if self.sets.is_empty() {
            egopat3d_runtime::checkpoint::saved_config(&dir)?
        } else {
            resolve(&ConfigSources {
                file: Some(dir.join(egopat3d_runtime::config::SAVED_CONFIG)),
                sets: self.sets.clone(),
                ..ConfigSources::default()
            })?
        };
        if let Some(source) = dataset.source() {
            saved.data.set_source(source);
        }
        Ok(saved)
    }

    /// The config these flags name, on `dataset` when given.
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
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Run folder: resolved config, metrics.jsonl, checkpoints/.
    #[arg(long, required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    /// Continue from the newest checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// Split each step's batch over these devices (e.g. `wgpu:0,wgpu:1`): `[train] devices`.
    #[arg(long, value_delimiter = ',', value_name = "D1,D2,...")]
    pub devices: Vec<String>,
}

/// Runs `egopat3d train`: one process, or one rank of an MPI job (`mpirun -np N egopat3d train
/// ...`, `srun egopat3d train ...`; the `mpi` feature).
pub fn run(args: Args) -> anyhow::Result<()> {
    in_world(|world| run_in(args, world))
}

fn run_in(args: Args, world: &Arc<World>) -> anyhow::Result<()> {
    let mut config_args = args.config.clone();
    if !args.devices.is_empty() {
        let names: Vec<String> = args.devices.iter().map(|d| format!("{d:?}")).collect();
        config_args
            .sets
            .push(format!("train.devices=[{}]", names.join(",")));
    }
    let config = config_args.resolve(&args.dataset)?;
    if config_args.print_if_asked(&config) {
        return Ok(());
    }
    let out = args.out.context("--out is required")?;
    let (dataset, cache) = open_data(&config)?;
    let options = TrainOptions {
        out: out.clone(),
        resume: args.resume,
        progress: true,
        world: world.clone(),
    };
    let run = train(&config, &dataset, &cache, &options, &args.device.choose()?)?;
    if let Some(last) = run.metrics.last().filter(|_| world.is_root()) {
        println!(
            "trained {} epochs: train loss {:.4}, val loss {:.4}; checkpoint {}",
            last.epoch,
            last.train_loss,
            last.val_loss,
            run.checkpoint.display()
        );
        if let Some(best) = egopat3d_runtime::checkpoint::best(&out)
            && let Ok(state) = egopat3d_runtime::checkpoint::read_state(&best)
        {
            println!(
                "test, predict and serve take the run's best epoch, {} (the lowest val loss): {}",
                state.epochs_done,
                best.display()
            );
        }
    }
    Ok(())
}

/// `egopat3d demo` / `demo --train`: synth `small` from `seed`, the default preset trained at
/// `scale`, tested and scored beside the Random baseline (a table and its plot, or JSON lines with
/// `json`), then the longest test clip streamed through the online predictor as a picture strip.
pub fn demo_train(
    (seed, json): (u64, bool),
    root: PathBuf,
    (scale, sets): (DemoScale, &[String]),
    device: &Device,
) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let options = DemoOptions {
        seed,
        root,
        presets: vec![egopat3d_runtime::config::presets::DEFAULT.to_string()],
        sets: sets.to_vec(),
        scale,
        progress: !json,
    };
    let outcome = run_demo(&options, device)?;
    let rows = &outcome.rows;
    let files =
        egopat3d_eval::write_reports(rows, &options.root).context("writing the demo's reports")?;
    let run = outcome.runs.first().context("the demo trained no preset")?;
    let clips = outcome.dataset.clips(DEMO_SPLIT)?.clips;
    let longest = (0..clips.len())
        .max_by_key(|&i| clips[i].len())
        .context("the synthetic set has no test clip")?;
    let strip_file = options.root.join("stream.png");
    let streamed = stream_clip_strip(
        &run.config,
        &run.run,
        outcome.dataset.clone(),
        &outcome.cache,
        (DEMO_SPLIT, longest),
        &strip_file,
    )?;
    if json {
        print!("{}", egopat3d_eval::json_lines(rows));
        return Ok(());
    }
    println!(
        "{} trained on synthetic `small` (seed {seed}), tested on {DEMO_SPLIT}; prediction error in cm:\n",
        run.preset
    );
    print!("{}", egopat3d_eval::markdown_table(rows));
    if let (Some(model), Some(random)) = (rows.first(), rows.last()) {
        println!(
            "\n{}: Overall {:.2} cm, {:.2}x Random's {:.2} cm ({:.1}x lower).",
            model.name,
            model.overall,
            model.overall / random.overall,
            random.overall,
            random.overall / model.overall
        );
    }
    println!(
        "streamed {} ({} frames) through the online predictor: {:.1} ms/frame, error {:.1} cm at \
         the first frame, {:.1} cm at the last",
        streamed.name,
        streamed.frames,
        streamed.ms_per_frame,
        100.0 * streamed.first_last_error[0],
        100.0 * streamed.first_last_error[1]
    );
    println!(
        "\ntable:  {}\nplot:   {}\nstream: {} (green: predicted target, blue: true target)\nrun:    {}\n(demo took {:.0} s)",
        files.json.display(),
        files.png.display(),
        strip_file.display(),
        run.run.display(),
        started.elapsed().as_secs_f64(),
    );
    Ok(())
}
