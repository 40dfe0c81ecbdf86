//! `egopat3d synth` (being built).

/// Flags of `egopat3d synth`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs `egopat3d synth`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("egopat3d synth is not built yet")
}
