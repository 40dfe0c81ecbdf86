//! `egopat3d eval`: scores result folders with the paper's protocol (the authors' eval.py), or
//! runs the Random baseline into a result folder and scores that.

use std::path::{Path, PathBuf};

use egopat3d_data::Dataset;
use egopat3d_eval::{
    EvalResult, evaluate_dir, json_lines, markdown_table, run_random_baseline, write_reports,
};

use super::common::DatasetArgs;

/// Baselines `eval --method` can run.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Table I's Random: per frame a uniform point in the box of the annotrain labels.
    Random,
}

/// Flags of `egopat3d eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Result folder ({scene}/{recording}/{start}-{end}.txt + _gt.txt), as test_DDP.py or
    /// egopat3d writes it; repeat to compare several. With --method: where the baseline writes
    /// (default results/{method}_{split}_seed{seed}).
    #[arg(long = "results", value_name = "DIR")]
    pub results: Vec<PathBuf>,
    /// Print one JSON object per folder per line instead of the Markdown table.
    #[arg(long)]
    pub json: bool,
    /// Where eval.csv, eval.json and eval.png go (default: the result folder, or the parent of
    /// the first one when several are compared).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run this baseline on the dataset first, then score it.
    #[arg(long, value_enum)]
    pub method: Option<Method>,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Split the baseline predicts (default annotest; annotest_unseen, annotest_unseen_v1, ...).
    #[arg(long)]
    pub split: Option<String>,
    /// Seed of the baseline's generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Let the baseline replace the clip files already in its result folder.
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs `egopat3d eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let folders = match args.method {
        Some(method) => vec![run_baseline(&args, method)?],
        None => {
            if args.results.is_empty() {
                anyhow::bail!(
                    "nothing to score: pass --results DIR (repeatable) or --method random with a dataset"
                );
            }
            if args.dataset.source().is_some() || args.split.is_some() {
                anyhow::bail!("--data/--rgb/--annotations/--split only go with --method");
            }
            args.results.clone()
        }
    };
    let mut results = folders
        .iter()
        .map(|dir| evaluate_dir(dir))
        .collect::<Result<Vec<EvalResult>, _>>()?;
    disambiguate_names(&mut results, &folders);
    let out = match &args.out {
        Some(out) => out.clone(),
        None if folders.len() == 1 => folders[0].clone(),
        None => folders[0]
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from(".")),
    };
    let files = write_reports(&results, &out)?;
    if args.json {
        print!("{}", json_lines(&results));
    } else {
        print!("{}", markdown_table(&results));
    }
    tracing::info!(
        "wrote {}, {}, {}",
        files.csv.display(),
        files.json.display(),
        files.png.display()
    );
    Ok(())
}

/// Runs the baseline into its result folder; returns the folder.
fn run_baseline(args: &Args, method: Method) -> anyhow::Result<PathBuf> {
    let source = args.dataset.require()?;
    let split = args.split.as_deref().unwrap_or("annotest");
    let dir = match args.results.as_slice() {
        [] => PathBuf::from(format!(
            "results/{}_{split}_seed{}",
            method_name(method),
            args.seed
        )),
        [dir] => dir.clone(),
        _ => anyhow::bail!("--method writes one result folder: give --results at most once"),
    };
    let data = Dataset::open(&source)?;
    let run = match method {
        Method::Random => run_random_baseline(&data, split, args.seed, &dir, args.overwrite)?,
    };
    tracing::info!(
        "{} clips of {split} written to {}",
        run.clips,
        dir.display()
    );
    Ok(dir)
}

fn method_name(method: Method) -> &'static str {
    match method {
        Method::Random => "random",
    }
}

/// Folders with the same last component are named by their path as given.
fn disambiguate_names(results: &mut [EvalResult], folders: &[PathBuf]) {
    let names: Vec<String> = results.iter().map(|r| r.name.clone()).collect();
    for (r, dir) in results.iter_mut().zip(folders) {
        if names.iter().filter(|n| **n == r.name).count() > 1 {
            r.name = dir.display().to_string();
        }
    }
}
