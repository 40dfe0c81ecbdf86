//! `egopat3d model` (being built).

/// Flags of `egopat3d model`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs `egopat3d model`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("egopat3d model is not built yet")
}
