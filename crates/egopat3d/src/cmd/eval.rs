//! `egopat3d eval` (being built).

/// Flags of `egopat3d eval`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs `egopat3d eval`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("egopat3d eval is not built yet")
}
