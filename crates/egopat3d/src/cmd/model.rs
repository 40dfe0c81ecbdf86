//! `egopat3d model summary`: parameter counts of a backbone, or of the network a preset or
//! config builds.

use anyhow::Context;
use burn::prelude::Device;
use egopat3d_model::backbone::{BackboneConfig, BackboneName};
use egopat3d_runtime::config::{Network, presets};
use egopat3d_runtime::model_config;

use super::common::DatasetArgs;
use super::train::ConfigArgs;

/// Flags of `egopat3d model`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand, Debug)]
enum Command {
    /// Print parameter counts (as PyTorch counts them: BatchNorm running statistics excluded).
    Summary(Summary),
}

/// Flags of `egopat3d model summary`.
#[derive(clap::Args, Debug)]
struct Summary {
    /// Count a backbone alone (convnext_tiny, resnet50, ...; convnext_mini and resnet_mini are
    /// the CPU-scale ones) instead of the network a config builds.
    #[arg(long, conflicts_with_all = ["preset", "config", "sets", "scale"])]
    backbone: Option<String>,
    /// With --backbone: keep torchvision's 1000-class classifier (the counts torchvision publishes).
    #[arg(long, requires = "backbone")]
    classifier: bool,
    /// The network of this config (default: the default preset).
    #[command(flatten)]
    config: ConfigArgs,
}

/// Runs `egopat3d model`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Summary(s) => summary(s),
    }
}

fn summary(s: Summary) -> anyhow::Result<()> {
    // Parameters are created lazily: counting allocates nothing.
    let device = Device::flex();
    if let Some(backbone) = &s.backbone {
        let backbone: BackboneName = backbone.parse()?;
        let net = BackboneConfig::new(backbone, 1024, s.classifier).init(&device);
        let what = if s.classifier {
            "1000-class classifier"
        } else {
            "Linear(-> 1024)"
        };
        println!(
            "{backbone} ({what}): {} parameters",
            group(net.parameter_count())
        );
        return Ok(());
    }
    let config = s.config.resolve(&DatasetArgs::default())?;
    if s.config.print_if_asked(&config) {
        return Ok(());
    }
    let name = match (&s.config.preset, &s.config.config) {
        (_, Some(file)) => file.display().to_string(),
        (Some(preset), None) => preset.clone(),
        (None, None) => presets::DEFAULT.to_string(),
    };
    let net = model_config::init_network(&config, &device).context("building the network")?;
    let points = || {
        format!(
            "{:?} on {} points, {}",
            config.pointcloud.backbone,
            config.pointcloud.points,
            if config.pointcloud.motion {
                "motion input"
            } else {
                "no motion input"
            }
        )
    };
    let rgb = || {
        format!(
            "{}, {}, {:?} temporal model, heads {}",
            config.model.backbone,
            if config.model.hand_input {
                "hand input"
            } else {
                "no hand input"
            },
            config.model.temporal,
            model_config::heads(&config).name()
        )
    };
    let shape = match config.model.network {
        Network::Rgb => rgb(),
        Network::PointCloud => format!("{}, LSTM, heads x/y/z", points()),
        Network::Full => format!("{}, with {}", rgb(), points()),
    };
    println!(
        "{name}: {shape}, D = {}, G = {}: {} parameters",
        config.model.width,
        config.head.bins,
        group(net.parameter_count())
    );
    Ok(())
}

/// 260614240 -> "260,614,240".
fn group(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}
