//! The `egopat3d` command line: one subcommand per pipeline stage.

mod cmd;
mod workflow;

use clap::{Parser, Subcommand};

/// Predict, online at every frame, the 3D point where a head-mounted camera wearer's hand is about to act.
#[derive(Parser)]
#[command(name = "egopat3d", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect a released dataset: clips per split, lengths, ground truth.
    Data(cmd::data::Args),
    /// Write the synthetic egocentric benchmark in the v1 or v2 layout.
    Synth(cmd::synth::Args),
    /// Score result folders with the paper's protocol (or run the Random baseline and score it).
    Eval(cmd::eval::Args),
    /// End to end on built-in synthetic data: synth, caches, baseline(s), evaluation table and plot.
    Demo(cmd::demo::Args),
    /// Model facts: parameter counts of backbones and presets.
    Model(cmd::model::Args),
    /// Train a config (preset, file, overrides) with checkpoints each epoch; --resume continues.
    Train(cmd::train::Args),
    /// Predict a split with a checkpoint and write the result folder (authors' layout).
    Test(cmd::test::Args),
    /// Train (or reuse) and test configs over seeds and print the averaged Table I.
    Table(cmd::table::Args),
    /// MediaPipe Hands on one image: landmarks as text or JSON, optionally drawn.
    Hands(cmd::hands::Args),
    /// MediaPipe Hands over every frame the loader uses, with tracking, into the landmark cache.
    Landmarks(cmd::landmarks::Args),
    /// Online prediction over frames, a video or a dataset clip: JSON lines per frame, optional drawings.
    Predict(cmd::predict::Args),
    /// Serve the online predictor over WebSocket to camera clients; optionally drive a UR arm.
    Serve(cmd::serve::Args),
    /// Play an MCAP recording (`--record`) back on a Foxglove server, or summarize it.
    Replay(cmd::replay::Args),
    /// Weights files: inspect a .pth/.safetensors, export a checkpoint to the authors' keys.
    Weights(cmd::weights::Args),
    /// A UR arm: its state over RTDE, a fake controller, the avoid / reach behaviours.
    Robot(cmd::robot::Args),
}

/// The log filter without `RUST_LOG`: our info lines, and the GPU stack's warnings only (cubecl
/// logs every kernel it autotunes at info).
const DEFAULT_LOG: &str =
    "info,cubecl_runtime=warn,cubecl_wgpu=warn,wgpu_core=warn,wgpu_hal=warn,naga=warn";

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG)),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    // Training keeps its freed memory for the next step; predict and serve give theirs back.
    if matches!(
        cli.command,
        Command::Train(_) | Command::Demo(_) | Command::Table(_)
    ) {
        egopat3d_runtime::memory::reuse_freed_memory();
    }
    let result = match cli.command {
        Command::Data(a) => cmd::data::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Model(a) => cmd::model::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Test(a) => cmd::test::run(a),
        Command::Table(a) => cmd::table::run(a),
        Command::Hands(a) => cmd::hands::run(a),
        Command::Landmarks(a) => cmd::landmarks::run(a),
        Command::Predict(a) => cmd::predict::run(a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Weights(a) => cmd::weights::run(a),
        Command::Robot(a) => cmd::robot::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
