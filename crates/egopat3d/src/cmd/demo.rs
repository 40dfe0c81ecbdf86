//! `egopat3d demo` (being built).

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
}

/// Runs `egopat3d demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.train {
        let root = std::path::PathBuf::from("runs/demo-train").join(format!("seed-{}", args.seed));
        return super::train::demo_train(args.seed, args.json, root);
    }
    anyhow::bail!("egopat3d demo is not built yet")
}
