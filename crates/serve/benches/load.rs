//! Load test of `egopat3d serve` on loopback: N clients stream 640x480 JPEG frames at F FPS each
//! for S seconds (more than the model can take), with the default preset at CPU scale (random
//! weights; `BENCH_CHECKPOINT=RUN` for a trained one). Prints, per client, frames served, FPS,
//! p50/p99 round-trip latency and drops; the process's RSS over time; then the same with one
//! client killed mid-stream and one sending garbage, to show the others unaffected.
//!
//! `cargo bench -p egopat3d-serve --bench load` (BENCH_CLIENTS=8 BENCH_FPS=30 BENCH_SECONDS=30;
//! BENCH_VIEW=page, as `serve` runs by default, or none, or record: the page and an MCAP
//! recording of every frame).

use std::io::Cursor;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use burn::prelude::*;
use egopat3d_data::HandLandmarks;
use egopat3d_online::{Predictor, PredictorOptions};
use egopat3d_runtime::config::{ConfigSources, resolve};
use egopat3d_runtime::model_config::init_model;
use egopat3d_serve::client::Client;
use egopat3d_serve::{ServeOptions, ServerMessage, View, ViewOptions, encode_frame, start};
use image::{DynamicImage, ImageFormat, RgbImage};

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn predictor() -> Result<Predictor, String> {
    let device = Device::flex();
    match std::env::var_os("BENCH_CHECKPOINT").map(PathBuf::from) {
        Some(run) => {
            let dir = egopat3d_runtime::checkpoint::locate(&run).map_err(|e| e.to_string())?;
            let config =
                egopat3d_runtime::checkpoint::saved_config(&dir).map_err(|e| e.to_string())?;
            Predictor::from_checkpoint(&config, &run, PredictorOptions::default(), &device)
                .map_err(|e| e.to_string())
        }
        None => {
            let config = resolve(&ConfigSources {
                overlays: vec!["cpu".into()],
                ..Default::default()
            })
            .map_err(|e| e.to_string())?;
            let model = init_model(&config, &device).map_err(|e| e.to_string())?;
            Predictor::new(&config, model, PredictorOptions::default(), &device)
                .map_err(|e| e.to_string())
        }
    }
}

fn jpeg() -> Vec<u8> {
    let image = RgbImage::from_fn(640, 480, |x, y| {
        image::Rgb([(x / 3) as u8, (y / 2) as u8, ((x + y) / 5) as u8])
    });
    let mut out = Cursor::new(Vec::new());
    DynamicImage::ImageRgb8(image)
        .write_to(&mut out, ImageFormat::Jpeg)
        .unwrap();
    out.into_inner()
}

fn hand() -> HandLandmarks {
    let mut xy = [[0.0; 2]; 21];
    for (i, p) in xy.iter_mut().enumerate() {
        *p = [0.4 + i as f32 / 100.0, 0.5 + i as f32 / 200.0];
    }
    HandLandmarks {
        xy,
        world: [[0.0; 3]; 21],
        right: true,
        score: 0.9,
    }
}

/// How a client behaves.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Camera,
    /// Streams like a camera, then drops its socket half-way, without a close.
    Killed,
    /// Random bytes and text at the camera's rate.
    Garbage,
}

#[derive(Default)]
struct Figures {
    sent: u64,
    predicted: u64,
    errors: u64,
    latencies_ms: Vec<f64>,
    replaced: u64,
    rate_limited: u64,
    rejected: u64,
}

impl Figures {
    /// Counts the prediction of frame `index`: its round trip, the stream's drops; the frames
    /// sent before it will get none (they were replaced).
    fn prediction(
        &mut self,
        sent_at: &mut std::collections::HashMap<u64, Instant>,
        index: u64,
        d: egopat3d_serve::Drops,
    ) {
        self.predicted += 1;
        if let Some(at) = sent_at.remove(&index) {
            self.latencies_ms.push(1e3 * at.elapsed().as_secs_f64());
        }
        sent_at.retain(|&i, _| i > index);
        (self.replaced, self.rate_limited, self.rejected) =
            (d.replaced, d.rate_limited, d.rejected);
    }
}

fn client(url: String, kind: Kind, fps: f64, seconds: f64, image: Vec<u8>) -> Figures {
    let (mut c, _) = Client::connect(&url, None).expect("connect");
    let mut f = Figures::default();
    let hand = hand();
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / fps);
    let stop = if kind == Kind::Killed {
        seconds / 2.0
    } else {
        seconds
    };
    let mut sent_at: std::collections::HashMap<u64, Instant> = Default::default();
    let mut next = start;
    let mut rng = 0x9e3779b97f4a7c15u64;
    let mut index = 0u64;
    loop {
        let now = Instant::now();
        if now.duration_since(start).as_secs_f64() >= stop {
            break;
        }
        if now >= next {
            let message = match kind {
                Kind::Garbage => {
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    (0..(rng % 500)).map(|i| (rng >> (i % 56)) as u8).collect()
                }
                _ => encode_frame(
                    now.duration_since(start).as_secs_f64(),
                    Some(index),
                    Some(Some(&hand)),
                    &image,
                ),
            };
            c.send_frame(message).expect("send");
            if kind == Kind::Garbage && index.is_multiple_of(2) {
                c.send_text("{\"type\":").expect("send");
            }
            sent_at.insert(index, now);
            f.sent += 1;
            index += 1;
            next += period;
            continue;
        }
        match c.try_receive(next - now) {
            Ok(Some(ServerMessage::Prediction {
                index, drops: d, ..
            })) => f.prediction(&mut sent_at, index, d),
            Ok(Some(ServerMessage::Error { .. })) => f.errors += 1,
            Ok(_) => {}
            Err(e) => panic!("client: {e}"),
        }
    }
    if kind == Kind::Killed {
        drop(c.into_socket());
        return f;
    }
    // the replies still on their way
    let drain = Instant::now();
    while drain.elapsed() < Duration::from_secs(2) {
        match c.try_receive(Duration::from_millis(200)) {
            Ok(Some(ServerMessage::Prediction {
                index, drops: d, ..
            })) => f.prediction(&mut sent_at, index, d),
            Ok(Some(_)) => f.errors += 1,
            Ok(None) => break,
            Err(_) => break,
        }
    }
    c.close();
    f
}

fn rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn scenario(name: &str, kinds: &[Kind], fps: f64, seconds: f64) {
    let options = ServeOptions {
        listen: "127.0.0.1:0".parse().unwrap(),
        max_fps: fps * 2.0,
        ..ServeOptions::default()
    };
    let mode: String = env("BENCH_VIEW", "page".to_string());
    let recording = std::env::temp_dir().join(format!("serve-load-{}.mcap", std::process::id()));
    let view = View::start(
        &ViewOptions {
            page: mode != "none",
            record: (mode == "record").then(|| recording.clone()),
            ..ViewOptions::default()
        },
        Default::default(),
    )
    .expect("view");
    let server = start(options, predictor, None, view.as_ref().map(View::sender)).expect("server");
    let url = format!("ws://{}/stream", server.local_addr());
    let image = jpeg();
    let rss_start = rss_mib();
    let clients: Vec<_> = kinds
        .iter()
        .map(|&kind| {
            let (url, image) = (url.clone(), image.clone());
            std::thread::spawn(move || client(url, kind, fps, seconds, image))
        })
        .collect();
    let mut rss = Vec::new();
    let started = Instant::now();
    while started.elapsed().as_secs_f64() < seconds {
        std::thread::sleep(Duration::from_secs(1));
        rss.push(rss_mib());
    }
    let figures: Vec<Figures> = clients.into_iter().map(|c| c.join().unwrap()).collect();
    let report = server.stop();
    if let Some(view) = view {
        let (skipped, imageless) = (view.skipped(), view.imageless());
        view.close().expect("closing the view");
        let size = std::fs::metadata(&recording).map_or(0, |m| m.len());
        let _ = std::fs::remove_file(&recording);
        println!(
            "view: {mode}; {imageless} frames shown without their image, {skipped} skipped{}",
            if size > 0 {
                format!(", recording {:.1} MiB", size as f64 / (1 << 20) as f64)
            } else {
                String::new()
            }
        );
    }
    println!(
        "\n## {name}: {} clients x {seconds} s at {fps} FPS, 640x480 JPEG, landmarks given",
        kinds.len()
    );
    println!(
        "| client | kind | sent | predicted | FPS served | p50 ms | p99 ms | replaced | rate-limited | rejected | errors |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut all = Vec::new();
    let mut served = 0;
    for (i, (kind, f)) in kinds.iter().zip(&figures).enumerate() {
        let mut l = f.latencies_ms.clone();
        l.sort_by(f64::total_cmp);
        let active = if *kind == Kind::Killed {
            seconds / 2.0
        } else {
            seconds
        };
        println!(
            "| {i} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} |",
            match kind {
                Kind::Camera => "camera",
                Kind::Killed => "killed half-way",
                Kind::Garbage => "garbage",
            },
            f.sent,
            f.predicted,
            f.predicted as f64 / active,
            percentile(&l, 0.5),
            percentile(&l, 0.99),
            f.replaced,
            f.rate_limited,
            f.rejected,
            f.errors
        );
        if *kind == Kind::Camera {
            all.extend(l);
            served += f.predicted;
        }
    }
    all.sort_by(f64::total_cmp);
    let rss_max = rss.iter().copied().fold(f64::NAN, f64::max);
    let rss_text: Vec<String> = rss.iter().map(|r| format!("{r:.0}")).collect();
    println!(
        "\ncamera clients: {:.1} frames/s served in all, p50 {:.1} ms, p99 {:.1} ms; RSS MiB {rss_start:.0} before, each second: {}",
        served as f64 / seconds,
        percentile(&all, 0.5),
        percentile(&all, 0.99),
        rss_text.join(" ")
    );
    let server_received: u64 = report.streams.iter().map(|s| s.received).sum();
    println!(
        "server: {} streams, {server_received} frame messages received, {} predicted",
        report.streams.len(),
        report.streams.iter().map(|s| s.predicted).sum::<u64>()
    );
    let half = rss.len() / 2;
    println!(
        "{}",
        serde_json::json!({
            "bench": format!("serve_{name}"),
            "clients": kinds.len(),
            "fps_offered_per_client": fps,
            "fps_served": served as f64 / seconds,
            "p50_ms": percentile(&all, 0.5),
            "p99_ms": percentile(&all, 0.99),
            "rss_mib_max": rss_max,
            "rss_mib_second_half_growth": rss.last().copied().unwrap_or(f64::NAN)
                - rss.get(half).copied().unwrap_or(f64::NAN),
        })
    );
}

fn main() {
    let clients: usize = env("BENCH_CLIENTS", 8);
    let fps: f64 = env("BENCH_FPS", 30.0);
    let seconds: f64 = env("BENCH_SECONDS", 30.0);
    scenario("load", &vec![Kind::Camera; clients], fps, seconds);
    let mut kinds = vec![Kind::Camera; clients];
    kinds.extend([Kind::Killed, Kind::Garbage]);
    scenario("faults", &kinds, fps, seconds);
}
