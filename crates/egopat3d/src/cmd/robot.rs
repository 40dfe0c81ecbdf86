//! `egopat3d robot`: a Universal Robots arm's state over RTDE, a fake controller on loopback, and
//! the avoid / reach behaviours driven by a predictions file (crates/robot).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use egopat3d_robot::behaviour::Setting;
use egopat3d_robot::commands::{self, RunOptions, StateOptions};
use egopat3d_robot::fake::FakeOptions;

/// Flags of `egopat3d robot`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand, Debug)]
enum Command {
    /// Read the arm's joints, TCP pose, robot mode and safety mode over RTDE.
    State {
        /// The controller's address.
        #[arg(long)]
        host: String,
        /// Its RTDE port.
        #[arg(long, default_value_t = 30004)]
        rtde_port: u16,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// A fake UR controller on loopback, driven by the 500 Hz simulator (RTDE, URScript,
    /// Dashboard), until interrupted.
    Fake {
        /// The address to bind.
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// RTDE port (0: a free one).
        #[arg(long, default_value_t = 30004)]
        rtde_port: u16,
        /// URScript port (0: a free one).
        #[arg(long, default_value_t = 30002)]
        script_port: u16,
        /// Dashboard port (0: a free one).
        #[arg(long, default_value_t = 29999)]
        dashboard_port: u16,
        /// Append every URScript line received to this file, one a line.
        #[arg(long, value_name = "FILE")]
        log: Option<PathBuf>,
    },
    /// Drive the arm with a behaviour from predicted targets (camera frame).
    Run {
        /// avoid (setting 1: retreat from the predicted target) or reach (setting 2).
        #[arg(long, value_enum)]
        behaviour: Behaviour,
        /// The controller's address.
        #[arg(long)]
        host: String,
        /// JSON lines `{"t": s, "target": [x, y, z], "confidence": c}`, replayed at their times.
        #[arg(long, value_name = "F.jsonl")]
        predictions: PathBuf,
        /// Camera to robot base: a 4x4 matrix (text or JSON) or MoveIt hand-eye YAML.
        #[arg(long, value_name = "FILE")]
        calibration: Option<PathBuf>,
        /// A fixed ball radius (m) for avoid instead of the ISO/TS 15066 separation distance.
        #[arg(long)]
        radius: Option<f64>,
        /// RTDE port.
        #[arg(long, default_value_t = 30004)]
        rtde_port: u16,
        /// URScript port (30002 secondary, 30003 real-time).
        #[arg(long, default_value_t = 30002)]
        script_port: u16,
    },
}

/// `--behaviour` values.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
enum Behaviour {
    /// Setting 1: move away while the target is within the ball around the TCP.
    Avoid,
    /// Setting 2: move to the target.
    Reach,
}

/// Runs `egopat3d robot`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::State {
            host,
            rtde_port,
            json,
        } => {
            let options = StateOptions {
                rtde_port,
                ..StateOptions::new(&host)
            };
            let state = commands::state(&options)?;
            let value = commands::state_json(&state);
            if json {
                println!("{value}");
            } else {
                println!("{}", serde_json::to_string_pretty(&value)?);
            }
        }
        Command::Fake {
            host,
            rtde_port,
            script_port,
            dashboard_port,
            log,
        } => {
            let fake = commands::fake(FakeOptions {
                host,
                rtde_port,
                script_port,
                dashboard_port,
                log,
                ..FakeOptions::default()
            })?;
            eprintln!(
                "fake UR10e controller: RTDE {}, URScript {}, Dashboard {} (Ctrl-C stops it)",
                fake.rtde_port(),
                fake.script_port(),
                fake.dashboard_port()
            );
            fake.wait(&AtomicBool::new(false));
        }
        Command::Run {
            behaviour,
            host,
            predictions,
            calibration,
            radius,
            rtde_port,
            script_port,
        } => {
            let setting = match behaviour {
                Behaviour::Avoid => Setting::Avoid,
                Behaviour::Reach => Setting::Reach,
            };
            let options = RunOptions {
                calibration,
                radius,
                rtde_port,
                script_port,
                ..RunOptions::new(setting, &host)
            };
            let points = commands::read_predictions(&predictions)?;
            let summary = commands::run(&options, points.into_iter())?;
            println!("{}", serde_json::to_string(&summary)?);
        }
    }
    Ok(())
}
