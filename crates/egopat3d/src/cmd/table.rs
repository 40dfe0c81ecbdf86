//! `egopat3d table`: train (or reuse) and test configs over seeds, print the averaged Table I and
//! each row's Overall by seed.

use std::path::PathBuf;

use crate::workflow::table::{TableEntry, TableOptions, run_table};
use egopat3d_eval::SeededRow;
use egopat3d_runtime::config::{ConfigSources, resolve};

use super::common::{DatasetArgs, DeviceArgs};
use super::train::open_data;

/// Flags of `egopat3d table`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Presets, one row each (repeatable).
    #[arg(long = "preset")]
    pub presets: Vec<String>,
    /// Config files, one row each (repeatable).
    #[arg(long = "config")]
    pub configs: Vec<PathBuf>,
    /// Overrides applied to every row (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Scale overlay for every row (`cpu`).
    #[arg(long)]
    pub scale: Option<String>,
    /// Seeds, comma-separated; each row is the mean over them.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Split to test on.
    #[arg(long, default_value = "annotest")]
    pub split: String,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Root of the runs: {out}/{name}/seed-{seed}/ (finished runs there are reused).
    #[arg(long, default_value = "runs/table")]
    pub out: PathBuf,
    /// Print JSON lines instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `egopat3d table`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let layer = |preset: Option<String>, file: Option<PathBuf>| ConfigSources {
        preset,
        file,
        overlays: args.scale.iter().cloned().collect(),
        sets: args.sets.clone(),
    };
    let mut named: Vec<(String, ConfigSources)> = args
        .presets
        .iter()
        .map(|p| (p.to_lowercase(), layer(Some(p.clone()), None)))
        .collect();
    for file in &args.configs {
        let name = file.file_stem().map_or_else(
            || file.display().to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        named.push((name, layer(None, Some(file.clone()))));
    }
    if named.is_empty() {
        anyhow::bail!("name at least one row: --preset NAME or --config FILE");
    }
    let mut entries = Vec::new();
    for (name, sources) in named {
        let mut config = resolve(&sources)?;
        if let Some(source) = args.dataset.source() {
            config.data.set_source(source);
        }
        entries.push(TableEntry { name, config });
    }
    let (dataset, cache) = open_data(&entries[0].config)?;
    let options = TableOptions {
        root: args.out.clone(),
        seeds: args.seeds,
        split: args.split,
        progress: !args.json,
    };
    let rows = run_table(&entries, &options, &dataset, &cache, &args.device.choose()?)?;
    let means: Vec<_> = rows.iter().map(SeededRow::mean).collect();
    if args.json {
        print!("{}", egopat3d_eval::json_lines(&means));
    } else {
        print!("{}", egopat3d_eval::markdown_table(&means));
        print!(
            "\nOverall by seed (cm), its spread (largest - smallest) and the mean against Random's:\n\n{}",
            egopat3d_eval::seed_table(&rows)
        );
        let paper = egopat3d_eval::paper_rows(&means);
        if !paper.is_empty() {
            print!(
                "\nThe paper's Table I (released EgoPAT3Dv2 data, seen test set), the same rows:\n\n{}",
                egopat3d_eval::markdown_table(&paper)
            );
        }
    }
    let files = egopat3d_eval::write_reports(&means, &args.out)?;
    let seeds = egopat3d_eval::write_seed_csv(&rows, &args.out)?;
    eprintln!(
        "table: {}, {}, by seed {}\nplot:  {}",
        files.csv.display(),
        files.json.display(),
        seeds.display(),
        files.png.display()
    );
    Ok(())
}
