//! `egopat3d model summary`: parameter counts of a backbone or of the whole network.

use anyhow::Context;
use burn::prelude::Device;
use egopat3d_model::backbone::{BackboneConfig, BackboneName};
use egopat3d_model::head::{HeadConfig, Heads};
use egopat3d_model::model::ModelConfig;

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
    /// Backbone name (convnext_tiny, resnet50, ...; convnext_mini is the CPU-scale one).
    #[arg(long, default_value = "convnext_tiny")]
    backbone: String,
    /// Keep torchvision's 1000-class classifier (the counts torchvision publishes).
    #[arg(long, conflicts_with = "network")]
    classifier: bool,
    /// Count the whole EgoPAT3Dv2 network instead of the backbone alone.
    #[arg(long)]
    network: bool,
    /// Without the hand-landmark input (the ablations' u_t = v_t).
    #[arg(long, requires = "network")]
    no_hand: bool,
    /// Which heads: twr (x, y, z) or all (+ hand-x, hand-y, time).
    #[arg(long, default_value = "all", requires = "network")]
    heads: String,
    /// Feature width D.
    #[arg(long, default_value_t = 1024, requires = "network")]
    width: usize,
    /// Bins per head G.
    #[arg(long, default_value_t = 5120, requires = "network")]
    bins: usize,
}

/// Runs `egopat3d model`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Summary(s) => summary(s),
    }
}

fn summary(s: Summary) -> anyhow::Result<()> {
    let backbone: BackboneName = s.backbone.parse()?;
    // Parameters are created lazily: counting allocates nothing.
    let device = Device::default();
    if !s.network {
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
    let heads = match s.heads.as_str() {
        "twr" => Heads::Twr,
        "all" => Heads::All,
        other => anyhow::bail!("--heads must be `twr` or `all`, got `{other}`"),
    };
    let config = ModelConfig::new()
        .with_backbone(backbone)
        .with_width(s.width)
        .with_hand_input(!s.no_hand)
        .with_heads(heads);
    let head = HeadConfig::new().with_bins(s.bins);
    let net = config
        .init(&head, &device)
        .context("building the network")?;
    let hand = if s.no_hand {
        "no hand input"
    } else {
        "hand input"
    };
    println!(
        "EgoPAT3Dv2 network, {backbone}, {hand}, heads {}, D = {}, G = {}: {} parameters",
        s.heads,
        s.width,
        s.bins,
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
