//! `egopat3d test`: predict a split with a checkpoint and write the result folder.

use std::path::PathBuf;
use std::sync::Arc;

use egopat3d_runtime::world::World;

use egopat3d_train::{TestOptions, test};

use super::common::{DatasetArgs, DeviceArgs, in_world};
use super::train::{ConfigArgs, open_data};

/// Flags of `egopat3d test`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub dataset: DatasetArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Checkpoint folder, its model.bpk, or a run folder (its newest checkpoint).
    #[arg(long, required_unless_present = "print_config")]
    pub checkpoint: Option<PathBuf>,
    /// Split to predict (annotest, annotest_unseen, ...).
    #[arg(long, default_value = "annotest")]
    pub split: String,
    /// Result folder ({scene}/{recording}/{start}-{end}.txt, as the authors' test_DDP.py writes).
    #[arg(long, required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    /// Skip post-processing.
    #[arg(long)]
    pub no_post: bool,
    /// Replace clip results already in --out.
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs `egopat3d test`: one process, or one rank of an MPI job (the ranks share the
/// recordings and write the folder one process writes).
pub fn run(args: Args) -> anyhow::Result<()> {
    in_world(|world| run_in(args, world))
}

fn run_in(args: Args, world: &Arc<World>) -> anyhow::Result<()> {
    // a checkpoint's own config, as predict and serve take it, unless the flags name another
    let config = match &args.checkpoint {
        Some(checkpoint) => args.config.for_checkpoint(&args.dataset, checkpoint)?,
        None => args.config.resolve(&args.dataset)?,
    };
    if args.config.print_if_asked(&config) {
        return Ok(());
    }
    let (Some(checkpoint), Some(out)) = (args.checkpoint, args.out) else {
        anyhow::bail!("--checkpoint and --out are required");
    };
    let (dataset, cache) = open_data(&config)?;
    let options = TestOptions {
        checkpoint,
        split: args.split,
        out: out.clone(),
        no_post: args.no_post,
        overwrite: args.overwrite,
        progress: true,
        world: world.clone(),
    };
    let run = test(&config, &dataset, &cache, &options, &args.device.choose()?)?;
    if !world.is_root() {
        return Ok(());
    }
    println!(
        "{} clips, {} frames, {:.1} frames/s; results in {}",
        run.clips,
        run.frames,
        run.frames_per_second,
        out.display()
    );
    Ok(())
}
