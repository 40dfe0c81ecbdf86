//! `egopat3d weights`: inspect a checkpoint's keys, export our checkpoint to the authors' keys.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args as ClapArgs, Subcommand};
use egopat3d_model::weights::{export_safetensors, inspect_file};
use egopat3d_runtime::{checkpoint, model_config};

/// Arguments of `egopat3d weights`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List every key of a .pth/.safetensors file: shape, dtype, and what it maps to (or why not).
    Inspect {
        /// The file.
        file: PathBuf,
    },
    /// Write our checkpoint as safetensors under the authors' Baseline_RGB keys
    /// (load_state_dict-ready in PyTorch).
    Export {
        /// Checkpoint folder, its model.bpk, or a run folder.
        #[arg(long)]
        checkpoint: PathBuf,
        /// Output .safetensors file.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Inspect { file } => inspect(file),
        Command::Export { checkpoint, out } => export(checkpoint, out),
    }
}

fn inspect(file: PathBuf) -> Result<()> {
    let report = inspect_file(&file)?;
    println!(
        "{}: {:?}, {} tensors",
        file.display(),
        report.kind,
        report.keys.len()
    );
    for key in &report.keys {
        let maps = match &key.maps_to {
            Ok(ours) => format!("-> {}", ours.join(", ")),
            Err(why) => format!("({why})"),
        };
        println!("{}  {:?}  {}  {maps}", key.key, key.shape, key.dtype);
    }
    Ok(())
}

fn export(checkpoint: PathBuf, out: PathBuf) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let dir = checkpoint::locate(&checkpoint)?;
    let config = checkpoint::saved_config(&dir)?;
    let net = checkpoint::load_model(&dir, model_config::init_model(&config, &device)?)?;
    let backbone = model_config::model_config(&config)?.backbone;
    let summary = export_safetensors(&net, backbone, &out)
        .with_context(|| format!("exporting {}", dir.display()))?;
    println!(
        "wrote {}: {} tensors, {} bytes",
        summary.path.display(),
        summary.tensors,
        summary.bytes
    );
    Ok(())
}
