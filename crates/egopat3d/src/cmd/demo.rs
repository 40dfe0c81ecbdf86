//! `egopat3d demo` (being built).

/// Flags of `egopat3d demo`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs `egopat3d demo`.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("egopat3d demo is not built yet")
}
