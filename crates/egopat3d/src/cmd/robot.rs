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

/// `egopat3d demo --hri`: the model (the checkpoint given, else the `demo --train` one, trained
/// or reused) streamed over the synthetic test clips into the simulated UR10e, both settings.
pub fn demo_hri(args: &super::demo::Args) -> anyhow::Result<()> {
    use crate::workflow::demo::{DEMO_SPLIT, DemoOptions, DemoScale, run_demo};
    use anyhow::Context;

    let started = std::time::Instant::now();
    let (config, model, dataset, cache, landmarks, root) = match &args.checkpoint {
        None => {
            let root = args.out.clone().unwrap_or_else(|| {
                PathBuf::from("runs/demo-train").join(format!("seed-{}", args.seed))
            });
            let options = DemoOptions {
                seed: args.seed,
                root: root.clone(),
                presets: vec![egopat3d_runtime::config::presets::DEFAULT.to_string()],
                sets: Vec::new(),
                scale: DemoScale::Cpu,
                progress: !args.json,
            };
            let outcome = run_demo(&options, &args.device.choose()?)?;
            let run = outcome.runs.into_iter().next().context("no trained run")?;
            let (dataset, cache) = (outcome.dataset, outcome.cache);
            (run.config, run.run, dataset, cache, outcome.landmarks, root)
        }
        Some(checkpoint) => {
            let root = args.out.clone().unwrap_or_else(|| {
                PathBuf::from("runs/demo-hri").join(format!("seed-{}", args.seed))
            });
            let preset = match args.synth {
                super::demo::SynthArg::Tiny => egopat3d_data::SynthPreset::Tiny,
                super::demo::SynthArg::Small => egopat3d_data::SynthPreset::Small,
            };
            let set = egopat3d_data::synth::generate(&egopat3d_data::SynthConfig {
                preset,
                seed: args.seed,
                layout: egopat3d_data::Layout::V2,
                out_dir: root.join("synth"),
            })
            .context("writing the synthetic set")?;
            let dataset = egopat3d_data::Dataset::open(&set.source)?;
            let cache = egopat3d_data::Cache::new(root.join("cache"));
            cache.fill_landmarks_from_sidecar(&dataset, &set.landmarks, &dataset.splits())?;
            let dir = egopat3d_runtime::checkpoint::locate(checkpoint)?;
            let mut config = egopat3d_runtime::checkpoint::saved_config(&dir)?;
            config.post.intrinsics = Some(set.intrinsics);
            (
                config,
                checkpoint.clone(),
                dataset,
                cache,
                set.landmarks,
                root,
            )
        }
    };
    let view = egopat3d_serve::View::start(
        &args.view.options(false, true),
        egopat3d_runtime::model_config::post_config(&config).intrinsics,
    )?;
    let outcome = crate::workflow::hri::run_hri(
        &config,
        &model,
        (&dataset, &cache),
        (DEMO_SPLIT, &landmarks),
        args.start_fraction,
        &root.join("hri"),
        view.as_ref().map(egopat3d_serve::View::sender).as_ref(),
    )?;
    if let Some(view) = view {
        view.close()?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&outcome.avoid)?);
        println!("{}", serde_json::to_string(&outcome.reach)?);
        return Ok(());
    }
    println!(
        "{} streamed over {} {DEMO_SPLIT} clips of the synthetic set (seed {}) into the simulated \
         UR10e; predictor {:.1} ms/frame, r = {:.3} m (ISO/TS 15066 separation at that latency), \
         the ball grown by {:.3} m for avoid (the predictor's 95th-percentile error on the \
         validation split)\n",
        model.display(),
        outcome.avoid.clips,
        args.seed,
        1e3 * outcome.latency_s,
        outcome.radius,
        outcome.margin
    );
    print!(
        "{}",
        egopat3d_robot::hri::table(&outcome.avoid, &outcome.reach, outcome.radius)
    );
    println!(
        "\npictures: {}\n          {}\n({:.0} s)",
        outcome.pictures[0].display(),
        outcome.pictures[1].display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
