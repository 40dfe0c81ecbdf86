//! `egopat3d replay`: plays an MCAP recording (`--record` of predict, serve, demo --hri) back on
//! a Foxglove server, or summarizes it.

use std::path::PathBuf;

use egopat3d_serve::replay::{ReplayOptions, replay};

/// Flags of `egopat3d replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The recording.
    pub file: PathBuf,
    /// Play it on a Foxglove WebSocket server at this address (port 0: a free one, printed);
    /// without it, only its channels are summarized.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<std::net::SocketAddr>,
    /// Times the recorded pace.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// With --foxglove: play it this many times (0: until Ctrl-C).
    #[arg(long, default_value_t = 1)]
    pub times: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `egopat3d replay`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let options = ReplayOptions {
        foxglove: args.foxglove,
        speed: args.speed,
        times: args.times,
    };
    let summary = replay(&args.file, &options, |port| {
        if let (Some(port), Some(addr)) = (port, args.foxglove) {
            // one line on stdout that scripts and tests wait for
            println!(
                "replaying {} on ws://{}:{port}",
                args.file.display(),
                addr.ip()
            );
        }
    })?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
        return Ok(());
    }
    for t in &summary.topics {
        println!(
            "{:<24} {:<26} {:>6} messages over {:.2} s",
            t.topic,
            t.schema.as_deref().unwrap_or(&t.encoding),
            t.messages,
            (t.last_ns - t.first_ns) as f64 / 1e9
        );
    }
    if let Some(cut) = &summary.cut_off {
        eprintln!(
            "{} is cut off after {} messages (the run was stopped before it closed the file): {cut}",
            args.file.display(),
            summary.messages
        );
    }
    Ok(())
}
