//! `egopat3d data`: look into a released (or synthetic) dataset.

use std::io::Write;

use anyhow::Context;
use egopat3d_data::{Dataset, SplitSummary};

use super::common::DatasetArgs;

/// Flags of `egopat3d data`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: DataCommand,
}

#[derive(clap::Subcommand, Debug)]
enum DataCommand {
    /// The clips each split's loader yields: a summary (clips per split, length histogram,
    /// skipped clips with reasons), or with --json one JSON object per clip with its ground truth.
    Inspect(InspectArgs),
}

/// Flags of `egopat3d data inspect`.
#[derive(clap::Args, Debug)]
struct InspectArgs {
    #[command(flatten)]
    dataset: DatasetArgs,
    /// Split to inspect (repeatable); default: every split present in the file.
    #[arg(long = "split", value_name = "NAME")]
    splits: Vec<String>,
    /// One JSON object per line per clip: split, scene, recording, start, end, target, gt.
    #[arg(long)]
    json: bool,
}

/// Runs `egopat3d data`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        DataCommand::Inspect(a) => inspect(a),
    }
}

fn inspect(args: InspectArgs) -> anyhow::Result<()> {
    let source = args.dataset.require()?;
    let ds = Dataset::open(&source)?;
    let splits = if args.splits.is_empty() {
        ds.splits()
    } else {
        args.splits
    };
    anyhow::ensure!(
        !splits.is_empty(),
        "{}: no annotation split in the file (expected one of {:?})",
        ds.annotations_file().display(),
        egopat3d_data::SPLITS
    );
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for split in &splits {
        let index = ds.clips(split)?;
        if args.json {
            for clip in &index.clips {
                serde_json::to_writer(&mut out, &ds.clip_record(clip)?)?;
                writeln!(out)?;
            }
        } else {
            write!(out, "{}", SplitSummary::new(split, &index))?;
        }
    }
    out.flush().context("writing to stdout")
}
