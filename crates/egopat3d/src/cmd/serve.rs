//! `egopat3d serve`: the online predictor behind a WebSocket server (crates/serve,
//! PROTOCOL.md); the stream that asks for it drives a UR arm (a real controller or the fake
//! one) through the robot crate's behaviours.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::Context;
use egopat3d_online::{HandsSetup, Predictor, PredictorOptions};
use egopat3d_robot::behaviour::{Prediction as RobotPoint, Setting};
use egopat3d_robot::commands::{self, RunOptions, RunSummary};
use egopat3d_robot::fake::FakeOptions;
use egopat3d_runtime::model_config::post_config;
use egopat3d_serve::{Published, RobotView, ServeOptions, View, ViewSender};

use super::common::{DatasetArgs, DeviceArgs, ViewArgs};
use super::train::ConfigArgs;

/// Flags of `egopat3d serve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Experiment config (default: the config saved in the checkpoint).
    #[command(flatten)]
    pub config: ConfigArgs,
    #[command(flatten)]
    pub device: DeviceArgs,
    /// Checkpoint folder, its model.bpk, a run folder (its newest checkpoint), or the authors' .pth / .safetensors.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Address to listen on (port 0: a free one, printed); other than loopback needs --token.
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: SocketAddr,
    /// Token clients present (`Authorization: Bearer T` or `?token=T`); default: $EGOPAT3D_SERVE_TOKEN.
    #[arg(long)]
    pub token: Option<String>,
    /// Frames a second one client may send; more are refused and counted.
    #[arg(long, default_value_t = 60.0)]
    pub max_fps: f64,
    /// Longest message, bytes.
    #[arg(long, default_value_t = 16 << 20)]
    pub max_message_bytes: usize,
    /// Seconds without a message before a connection is closed.
    #[arg(long, default_value_t = 30.0)]
    pub idle_timeout: f64,
    /// Most streams at once.
    #[arg(long, default_value_t = 32)]
    pub max_streams: usize,
    /// Stop after this many seconds (default: at Ctrl-C).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Directory with MediaPipe's .tflite files, for frames sent without landmarks.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// A UR controller to drive with the stream that connects with `?robot=1`.
    #[arg(long, value_name = "HOST", conflicts_with = "robot_fake")]
    pub robot: Option<String>,
    /// Drive a fake UR10e controller (the 500 Hz simulator on loopback) instead.
    #[arg(long)]
    pub robot_fake: bool,
    /// What the robot does with the predictions.
    #[arg(long, value_enum, default_value = "avoid")]
    pub behaviour: Behaviour,
    /// Camera to robot base: a 4x4 matrix (text or JSON) or MoveIt hand-eye YAML.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// A fixed ball radius (m) for avoid instead of the ISO/TS 15066 separation distance.
    #[arg(long)]
    pub radius: Option<f64>,
    /// Print the final report (per stream: frames received, predicted, drops) as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub view: ViewArgs,
    /// No browser page at `GET /` (it is on by default, behind the same token as the streams).
    #[arg(long)]
    pub no_page: bool,
}

/// `--behaviour` values.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum Behaviour {
    /// Setting 1: move away while the target is within the ball around the TCP.
    Avoid,
    /// Setting 2: move to the target.
    Reach,
}

/// Runs `egopat3d serve`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args
        .config
        .for_checkpoint(&DatasetArgs::default(), &args.checkpoint)?;
    if args.config.print_if_asked(&config) {
        return Ok(());
    }
    let seconds = |flag: &str, s: f64| {
        if s.is_finite() && s > 0.0 {
            Ok(Duration::from_secs_f64(s))
        } else {
            anyhow::bail!("{flag}: {s} is not a positive number of seconds")
        }
    };
    let options = ServeOptions {
        listen: args.listen,
        // the environment keeps the token out of `ps`
        token: args
            .token
            .clone()
            .or_else(|| std::env::var("EGOPAT3D_SERVE_TOKEN").ok()),
        max_message_bytes: args.max_message_bytes,
        max_fps: args.max_fps,
        idle_timeout: seconds("--idle-timeout", args.idle_timeout)?,
        max_streams: args.max_streams,
        ..ServeOptions::default()
    };
    let limit = args
        .duration
        .map(|s| seconds("--duration", s))
        .transpose()?;
    let device = args.device.choose()?;
    let predictor_options = PredictorOptions {
        hands: HandsSetup::find(args.models.as_deref().or(config.hand.models_dir.as_deref())),
        idle_timeout: options.idle_timeout * 2,
        ..Default::default()
    };
    let view = View::start(
        &args.view.options(!args.no_page, false),
        post_config(&config).intrinsics,
    )?;
    let sender = view.as_ref().map(View::sender);
    let (robot, drive) = start_robot(&args, sender.clone())?;
    let checkpoint = args.checkpoint.clone();
    let make = move || {
        Predictor::from_checkpoint(&config, &checkpoint, predictor_options, &device)
            .map_err(|e| e.to_string())
    };
    let server = egopat3d_serve::start(options, make, drive, sender)
        .with_context(|| format!("serving {}", args.checkpoint.display()))?;
    // One line on stdout that scripts and tests wait for.
    println!(
        "serving {} on ws://{}{}",
        args.checkpoint.display(),
        server.local_addr(),
        egopat3d_serve::STREAM_PATH
    );
    if !args.no_page {
        eprintln!("page: http://{}/", server.local_addr());
    }
    if let Some(port) = view.as_ref().and_then(View::port) {
        eprintln!(
            "Foxglove live view: ws://{}:{port}",
            server.local_addr().ip()
        );
    }
    let report = server.run_until_interrupted(limit)?;
    let summary = robot
        .map(|r| {
            r.join()
                .unwrap_or(Err(egopat3d_robot::commands::RobotError::ControlLoop))
        })
        .transpose();
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        for s in &report.streams {
            eprintln!(
                "stream {} ({}): {} frames received, {} predicted; replaced {}, rate-limited {}, \
                 rejected {}, replies unsent {}",
                s.stream,
                s.peer,
                s.received,
                s.predicted,
                s.drops.replaced,
                s.drops.rate_limited,
                s.drops.rejected,
                s.drops.unsent
            );
        }
    }
    match summary {
        Ok(Some(s)) => eprintln!(
            "robot: {} predictions taken, {} dropped, {} URScript commands, ball radius {:.3} m",
            s.predictions, s.dropped, s.commands, s.radius_m
        ),
        Ok(None) => {}
        Err(e) => anyhow::bail!("the robot: {e}"),
    }
    if let Some(view) = view {
        let (imageless, skipped) = (view.imageless(), view.skipped());
        if imageless + skipped > 0 {
            eprintln!(
                "view: {imageless} frames shown and recorded without their image, {skipped} \
                 skipped (the view was behind)"
            );
        }
        view.close()?;
    }
    Ok(())
}

/// The robot's control loop on its own thread, fed by the driving stream's predictions; None
/// without `--robot` / `--robot-fake`.
type RobotThread = std::thread::JoinHandle<Result<RunSummary, commands::RobotError>>;

fn start_robot(
    args: &Args,
    view: Option<ViewSender>,
) -> anyhow::Result<(Option<RobotThread>, Option<mpsc::Sender<Published>>)> {
    let setting = match args.behaviour {
        Behaviour::Avoid => Setting::Avoid,
        Behaviour::Reach => Setting::Reach,
    };
    let (mut options, fake) = match (&args.robot, args.robot_fake) {
        (Some(host), _) => (RunOptions::new(setting, host), None),
        (None, true) => {
            let fake = commands::fake(FakeOptions {
                rtde_port: 0,
                script_port: 0,
                dashboard_port: 0,
                ..FakeOptions::default()
            })?;
            let mut options = RunOptions::new(setting, "127.0.0.1");
            (options.rtde_port, options.script_port) = (fake.rtde_port(), fake.script_port());
            eprintln!(
                "fake UR10e controller: RTDE {}, URScript {}, Dashboard {}",
                fake.rtde_port(),
                fake.script_port(),
                fake.dashboard_port()
            );
            (options, Some(fake))
        }
        (None, false) => return Ok((None, None)),
    };
    options.calibration = args.calibration.clone();
    // the view shows the TCP where the predictions are: in the camera's frame
    let to_camera = match &args.calibration {
        Some(path) => egopat3d_robot::calibration::load(path)?.inverse(),
        None => egopat3d_robot::pose::Transform::IDENTITY,
    };
    let ball = matches!(setting, Setting::Avoid);
    let mut shown: Option<std::time::Instant> = None;
    let observe = move |state: &egopat3d_robot::sim::RobotState, radius: f64| {
        let Some(view) = &view else { return };
        // ten states a second are enough to watch
        if shown.is_some_and(|t| t.elapsed() < Duration::from_millis(100)) {
            return;
        }
        shown = Some(std::time::Instant::now());
        view.robot(RobotView {
            time_ns: egopat3d_serve::unix_ns(),
            // the TCP in the cameras' frame, which the view puts at the world's
            frame_id: "world".into(),
            hand: None,
            target: None,
            tcp: to_camera.apply(state.tcp()),
            ball: ball.then_some(radius),
            state_json: commands::state_json(state).to_string(),
        });
    };
    options.radius = args.radius;
    // a live stream: act on each prediction as it comes
    options.pace = false;
    let (tx, rx) = mpsc::channel::<Published>();
    let thread = std::thread::Builder::new()
        .name("robot".into())
        .spawn(move || {
            let _fake = fake;
            let points = rx.into_iter().map(|p| RobotPoint {
                t: p.t,
                target: p.target,
                confidence: p.confidence,
            });
            commands::run_observed(&options, points, observe)
        })
        .context("starting the robot's thread")?;
    Ok((Some(thread), Some(tx)))
}
