//! egopat3d's full online pipeline (MediaPipe Hands in tracking mode + network + post) on 224x224
//! frames, one stream, beside the PyTorch reference on the same frames in the same run.
//!
//! Prints, per inference engine (Burn; the kernels in f32 and bf16), each run in its own process:
//! FPS, the profile (hands, preprocess, network, post; backbone vs the rest; Burn's LSTM vs
//! heads; ms per frame), FLOP/s against the CPU's measured FMA peak and GEMM rate, the weight
//! bytes per frame after the backbone against the measured read bandwidth (the limits measured
//! once, by the parent, before any engine runs), peak RSS (VmHWM) of
//! the single-stream predictor; then, when the Python venvs exist, the reference's FPS and the ratio
//! to the fastest engine.
//!
//! Run: `cargo bench -p egopat3d-online --bench online`. Env: EGOPAT3D_BENCH_FRAMES (default 24);
//! EGOPAT3D_REF_VENV (torch + torchvision venv, default .cache/torch-venv);
//! EGOPAT3D_MEDIAPIPE_VENV (mediapipe venv, default .cache/mediapipe-venv, or the torch venv when
//! it has mediapipe); EGOPAT3D_MEDIAPIPE_MODELS (the .tflite files, default .cache/mediapipe-models).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use burn::module::Module;
use burn::prelude::*;
use egopat3d_data::{Dataset, Layout, SynthConfig, SynthPreset};
use egopat3d_model::temporal::TemporalNet;
use egopat3d_online::predictor::inference_model;
use egopat3d_online::{Frame, HandsSetup, InferenceNet, Predictor, PredictorOptions, StreamId};
use egopat3d_runtime::bench::{BenchLine, Limits, measure_limits, median};
use egopat3d_runtime::checkpoint::{self, TrainState};
use egopat3d_runtime::config::{ConfigSources, ExperimentConfig, resolve};
use egopat3d_runtime::model_config::model_config;
use image::{DynamicImage, RgbImage};

const SIZE: u32 = 224;

/// The engines compared, as `[inference]` values: (engine, precision).
const ENGINES: [(&str, &str); 3] = [("burn", "f32"), ("kernels", "f32"), ("kernels", "bf16")];

/// Env var that makes this binary one engine's child run over a folder of frames.
const CHILD: &str = "EGOPAT3D_BENCH_CHILD";

/// Env var naming the checkpoint folder the child loads, as `predict --checkpoint` does.
const CHECKPOINT: &str = "EGOPAT3D_BENCH_CHECKPOINT";

/// Env var carrying the parent's measured limits to every child (FMA FLOP/s, GEMM FLOP/s, read
/// bytes/s), so every engine is set against the same figures, measured once with no engine
/// running.
const LIMITS: &str = "EGOPAT3D_BENCH_LIMITS";

fn main() {
    if let Ok(spec) = std::env::var(CHILD) {
        return child(&spec);
    }
    let n: usize = std::env::var("EGOPAT3D_BENCH_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(24);
    let root = tempfile::tempdir().expect("temp dir");
    let frames = frames(root.path(), n);
    let frames_dir = root.path().join("frames");
    // A randomly initialised model saved as a checkpoint, which every engine loads as a user's
    // `predict --checkpoint` does (its peak RSS is that of loading a real one).
    let checkpoint = save_random_checkpoint(root.path());
    println!(
        "{} frames of {SIZE}x{SIZE} (synth tiny, resized as the frame cache does); each engine in \
         its own process (for its peak RSS), one stream",
        frames.len()
    );
    let limits = measure_limits();
    println!("{}", limits.describe());
    let limits_env = Peaks::of(&limits).to_env();
    let mut by_engine = Vec::new();
    for (engine, precision) in ENGINES {
        let out = Command::new(std::env::current_exe().expect("bench binary"))
            .env(
                CHILD,
                format!("{engine}:{precision}:{}", frames_dir.display()),
            )
            .env(CHECKPOINT, &checkpoint)
            .env(LIMITS, &limits_env)
            .output()
            .expect("child bench");
        let text = String::from_utf8_lossy(&out.stdout);
        print!("{text}");
        if !out.status.success() {
            println!(
                "{engine} {precision} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let value = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.trim().parse::<f64>().ok())
        };
        if let Some(fps) = value("FPS ") {
            let measured = Measured {
                fps,
                rss_mib: value("RSS "),
                peak_fraction: value("PEAK "),
            };
            by_engine.push(((engine, precision), measured));
        }
    }
    let references = reference(&frames_dir, frames.len(), &by_engine);
    for (bench, precision, reference) in [
        ("online_f32", "f32", references.f32),
        ("online_bf16", "bf16", references.bf16),
    ] {
        if let Some(m) = kernels_at(&by_engine, precision) {
            let mut line = BenchLine::fps(bench, m.fps, reference);
            line.rss_mib = m.rss_mib;
            line.peak_fraction = m.peak_fraction;
            line.print();
        }
    }
}

/// The default preset's model, randomly initialised, saved as the best checkpoint of a run under
/// `root`; returns the checkpoint folder.
fn save_random_checkpoint(root: &Path) -> PathBuf {
    let config = bench_config("kernels", "f32");
    let model = inference_model(&config, &Device::flex()).expect("model");
    let state = TrainState {
        epochs_done: 0,
        steps: 0,
        seed: config.train.seed,
        metrics: Vec::new(),
    };
    checkpoint::save_best(&root.join("run"), &model, &state, &config).expect("checkpoint")
}

/// The default preset run by `engine` at `precision`.
fn bench_config(engine: &str, precision: &str) -> ExperimentConfig {
    resolve(&ConfigSources {
        sets: vec![
            format!("inference.engine={engine}"),
            format!("inference.precision={precision}"),
        ],
        ..Default::default()
    })
    .expect("default preset")
}

/// One engine's figures, read from its process's output.
struct Measured {
    fps: f64,
    rss_mib: Option<f64>,
    peak_fraction: Option<f64>,
}

/// The kernels engine's figures at `precision`, where it ran.
fn kernels_at<'a>(
    by_engine: &'a [((&str, &str), Measured)],
    precision: &str,
) -> Option<&'a Measured> {
    by_engine
        .iter()
        .find(|((e, p), _)| *e == "kernels" && *p == precision)
        .map(|(_, m)| m)
}

/// The reference pipeline's FPS in f32 and under bf16 autocast, where each ran.
#[derive(Default)]
struct References {
    f32: Option<f64>,
    bf16: Option<f64>,
}

/// One engine (`engine:precision:frames dir`) over the frames: FPS, the profile, FLOP/s, RSS.
fn child(spec: &str) {
    let mut parts = spec.splitn(3, ':');
    let (engine, precision, dir) = (
        parts.next().expect("engine"),
        parts.next().expect("precision"),
        PathBuf::from(parts.next().expect("frames dir")),
    );
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("frames dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    let frames: Vec<RgbImage> = files
        .iter()
        .map(|f| image::open(f).expect("frame").to_rgb8())
        .collect();
    let device = Device::flex();
    let config = bench_config(engine, precision);
    let models = std::env::var_os("EGOPAT3D_MEDIAPIPE_MODELS").map_or_else(
        || workspace().join(".cache/mediapipe-models"),
        PathBuf::from,
    );
    let hands = HandsSetup::find(Some(&models));
    let options = PredictorOptions {
        hands: hands.clone(),
        ..Default::default()
    };
    // What `Predictor::from_checkpoint` does, with the model kept for its FLOP count first.
    let saved = PathBuf::from(std::env::var_os(CHECKPOINT).expect("checkpoint folder"));
    let model = inference_model(&config, &device).expect("model");
    let model = checkpoint::load_model(&saved, model).expect("checkpoint");
    let flops = flops(&model, &config);
    let burn_parts = (engine == "burn").then(|| network_parts(&model, &frames, &device));
    let mut predictor = Predictor::new(&config, model, options, &device).expect("predictor");
    println!(
        "\n== egopat3d, engine {} on flex ({} threads): {} D={} G={} (random init loaded from a checkpoint, x/y/z heads) ==",
        predictor.network().describe(),
        rayon_threads(),
        config.model.backbone,
        config.model.width,
        config.head.bins,
    );
    if hands.is_none() {
        println!(
            "MediaPipe models missing: hands are NOT timed (scripts/fetch-mediapipe-models.sh)"
        );
    }
    let frame = |img: &RgbImage| {
        let f = Frame::new(DynamicImage::ImageRgb8(img.clone()));
        if hands.is_some() {
            f
        } else {
            f.with_landmarks(None)
        }
    };
    let stream = StreamId(0);
    for img in frames.iter().take(2) {
        predictor.predict(stream, frame(img)).expect("warm-up");
    }
    predictor.reset(stream);
    predictor.reset_profile();
    let started = Instant::now();
    let mut with_hand = 0;
    for img in &frames {
        let p = predictor.predict(stream, frame(img)).expect("predict");
        with_hand += usize::from(p.hand.is_some());
    }
    let seconds = started.elapsed().as_secs_f64();
    let fps = frames.len() as f64 / seconds;
    let hwm = egopat3d_runtime::bench::peak_rss_mib();
    let profile = predictor.profile().clone();
    println!(
        "full pipeline: {fps:.2} FPS ({:.1} ms/frame), hand found in {with_hand}/{} frames",
        1e3 / fps,
        frames.len()
    );
    println!(
        "predictor stages, ms/frame: hands {:.1} (on its own thread, beside the backbone), \
         preprocess {:.1}, network {:.1} (wall, overlapping hands), post {:.3}",
        profile.per_frame_ms(profile.hands),
        profile.per_frame_ms(profile.preprocess),
        profile.per_frame_ms(profile.network),
        profile.per_frame_ms(profile.post)
    );
    let split = split_times(predictor.network(), &frames, &device);
    println!(
        "network alone (no hands beside it, median), ms/frame: backbone {:.1}, MLPs + LSTM + x/y/z heads {:.1}",
        split.0, split.1
    );
    if let Some(parts) = &burn_parts {
        println!(
            "burn parts (timed separately, median), ms/frame: backbone {:.1}, hand+fusion MLPs + LSTM {:.1}, x/y/z heads {:.1}",
            parts.backbone_ms, parts.temporal_ms, parts.heads_ms
        );
    }
    let network_s = (split.0 + split.1) / 1e3;
    let limits = Peaks::for_child();
    // bf16 runs on the CPU's bf16 units where it has them: set against their peak.
    let (peak, peak_name) = match (precision, limits.bf16_flops) {
        ("bf16", Some(flops)) => (flops, "bf16 dot"),
        _ => (limits.fma_flops, "f32 FMA"),
    };
    // The part after the backbone reads each weight at most once per frame (2 FLOP a weight):
    // memory-bound. The layers after a ReLU skip the weight rows of zero inputs (about half), so
    // their bytes and FLOP are counted as if every row were read.
    let weight_bytes = if precision == "bf16" { 2.0 } else { 4.0 };
    let rest_bytes = (flops.total - flops.backbone) / 2.0 * weight_bytes;
    println!(
        "FLOP per frame {:.2} G (backbone {:.2} G from torchvision's MACs, linear layers 2 x params, \
         skipped zero inputs included); the network alone reached {:.1} GFLOP/s = {:.1}% of the \
         measured {peak_name} peak ({:.1}% of the measured f32 GEMM); backbone {:.1} GFLOP/s; MLPs + LSTM + \
         heads hold {:.0} MB of weights, {:.1} GB/s per frame if every one were read = {:.1}% of the \
         measured read bandwidth (the layers after a ReLU read only the rows of nonzero inputs)",
        flops.total / 1e9,
        flops.backbone / 1e9,
        flops.total / network_s / 1e9,
        100.0 * flops.total / network_s / peak,
        100.0 * flops.total / network_s / limits.gemm_flops,
        flops.backbone / (split.0 / 1e3) / 1e9,
        rest_bytes / 1e6,
        rest_bytes / (split.1 / 1e3) / 1e9,
        100.0 * rest_bytes / (split.1 / 1e3) / limits.read_bandwidth,
    );
    println!("peak RSS (VmHWM) of this single-stream process: {hwm:.0} MiB");
    println!("FPS {fps:.3}");
    println!("RSS {hwm:.1}");
    println!("PEAK {:.4}", flops.total / network_s / peak);
}

/// The machine's figures a child sets its own against: f32 FMA and GEMM FLOP/s, read bytes/s,
/// the bf16 dot-product FLOP/s where measured.
struct Peaks {
    fma_flops: f64,
    gemm_flops: f64,
    read_bandwidth: f64,
    bf16_flops: Option<f64>,
}

impl Peaks {
    fn of(limits: &Limits) -> Self {
        Self {
            fma_flops: limits.fma_flops,
            gemm_flops: limits.gemm_flops,
            read_bandwidth: limits.read_bandwidth,
            bf16_flops: limits.bf16_flops,
        }
    }

    /// As [`LIMITS`] carries them (a bf16 peak of 0: none measured).
    fn to_env(&self) -> String {
        format!(
            "{} {} {} {}",
            self.fma_flops,
            self.gemm_flops,
            self.read_bandwidth,
            self.bf16_flops.unwrap_or(0.0)
        )
    }

    /// The parent's ([`LIMITS`]) when it started this child, else measured here.
    fn for_child() -> Self {
        let parent = std::env::var(LIMITS).ok().and_then(|text| {
            let values: Vec<f64> = text.split(' ').filter_map(|v| v.parse().ok()).collect();
            match values[..] {
                [fma_flops, gemm_flops, read_bandwidth, bf16] => Some(Self {
                    fma_flops,
                    gemm_flops,
                    read_bandwidth,
                    bf16_flops: (bf16 > 0.0).then_some(bf16),
                }),
                _ => None,
            }
        });
        parent.unwrap_or_else(|| {
            let limits = measure_limits();
            println!("{}", limits.describe());
            Self::of(&limits)
        })
    }
}

/// Backbone alone and the rest of the step alone, median ms per frame over the frames.
fn split_times(net: &InferenceNet, frames: &[RgbImage], device: &Device) -> (f64, f64) {
    let (mut backbone, mut rest) = (Vec::new(), Vec::new());
    let mut state = None;
    for img in frames {
        let image = tensor_of(img, device);
        let landmarks = Tensor::<2>::zeros([1, 42], device);
        let t = Instant::now();
        let v = net.visual(image).expect("backbone");
        let _ = v.clone().into_data();
        backbone.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let (next, out) = net
            .step_from_visual_feature(state, v, landmarks)
            .expect("step");
        let _ = out.x.into_data();
        state = Some(next);
        rest.push(t.elapsed().as_secs_f64() * 1e3);
    }
    (median(backbone), median(rest))
}

/// One 224x224 frame as the network's normalized input [1, 3, H, W].
fn tensor_of(img: &RgbImage, device: &Device) -> Tensor<4> {
    let mut pixels = Vec::new();
    egopat3d_runtime::pixels::append_chw(
        img.as_raw(),
        SIZE as usize,
        egopat3d_runtime::config::Normalize::Imagenet,
        &mut pixels,
    );
    Tensor::<4>::from_data(
        TensorData::new(pixels, [1, 3, SIZE as usize, SIZE as usize]),
        device,
    )
}

/// `n` synth tiny frames (a few recordings, in order) resized to 224x224, also saved as PNGs
/// in `root/frames` for the reference.
fn frames(root: &Path, n: usize) -> Vec<RgbImage> {
    let set = egopat3d_data::synth::generate(&SynthConfig {
        preset: SynthPreset::Tiny,
        seed: 1,
        layout: Layout::V2,
        out_dir: root.join("synth"),
    })
    .expect("synth tiny");
    let ds = Dataset::open(&set.source).expect("open synth");
    let dir = root.join("frames");
    std::fs::create_dir_all(&dir).expect("frames dir");
    let mut out = Vec::new();
    'all: for r in &set.recordings {
        for f in ds.frame_numbers(&r.scene, &r.recording).expect("frames") {
            let raw = ds
                .frame_rgb(&r.scene, &r.recording, f, SIZE)
                .expect("frame");
            let img = RgbImage::from_raw(SIZE, SIZE, raw).expect("224x224");
            img.save(dir.join(format!("{:06}.png", out.len())))
                .expect("png");
            out.push(img);
            if out.len() == n {
                break 'all;
            }
        }
    }
    out
}

struct Flops {
    backbone: f64,
    total: f64,
}

/// FLOP of one frame: the backbone's MACs as torchvision counts them, every Linear as 2 x its
/// parameters.
fn flops(model: &egopat3d_model::model::Egopat3dNet, config: &ExperimentConfig) -> Flops {
    let TemporalNet::Lstm(lstm) = &model.temporalnet else {
        panic!("the default preset has an LSTM");
    };
    let params = |m: &dyn Fn() -> usize| 2.0 * m() as f64;
    let heads = params(&|| model.x.num_params() + model.y.num_params() + model.z.num_params());
    let hand = params(&|| {
        model.hand.as_ref().map_or(0, |m| m.num_params())
            + model.fine.as_ref().map_or(0, |m| m.num_params())
            + lstm.num_params()
    });
    let backbone = 2.0
        * model_config(config)
            .expect("the default preset")
            .backbone_config()
            .macs(SIZE as usize)
            .expect("the default preset's ConvNeXt has a MAC count");
    Flops {
        backbone,
        total: backbone + hand + heads,
    }
}

struct Parts {
    backbone_ms: f64,
    temporal_ms: f64,
    heads_ms: f64,
}

/// Burn's backbone, hand/fusion MLPs + LSTM, and heads timed one by one on the frames.
fn network_parts(
    model: &egopat3d_model::model::Egopat3dNet,
    frames: &[RgbImage],
    device: &Device,
) -> Parts {
    let TemporalNet::Lstm(lstm) = &model.temporalnet else {
        panic!("the default preset has an LSTM");
    };
    let (hand, fine) = (
        model.hand.as_ref().expect("hand MLP"),
        model.fine.as_ref().expect("fusion MLP"),
    );
    let sync = |t: Tensor<2>| t.into_data();
    let (mut backbone, mut temporal, mut heads) = (Vec::new(), Vec::new(), Vec::new());
    let mut states = None;
    for img in frames {
        let image = tensor_of(img, device);
        let landmarks = Tensor::<2>::zeros([1, 42], device);
        let t = Instant::now();
        let v = model.rgb_backbone.forward(image);
        let _ = sync(v.clone());
        backbone.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let u = fine.forward(Tensor::cat(vec![v, hand.forward(landmarks)], 1));
        let s = states
            .take()
            .unwrap_or_else(|| model.initial_state(u.clone()));
        let (o, s) = lstm.forward(u.unsqueeze_dim(1), s);
        let o: Tensor<2> = o.squeeze_dim(1);
        let _ = sync(o.clone());
        states = Some(s);
        temporal.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        for head in [&model.x, &model.y, &model.z] {
            let _ = sync(head.forward(o.clone()));
        }
        heads.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Parts {
        backbone_ms: median(backbone),
        temporal_ms: median(temporal),
        heads_ms: median(heads),
    }
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// The workspace root (benches run in the crate's folder).
fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn venv_python(var: &str, default: &str) -> Option<PathBuf> {
    let dir = std::env::var_os(var).map_or_else(|| workspace().join(default), PathBuf::from);
    let python = dir.join("bin/python");
    python.is_file().then_some(python)
}

/// Runs one side of scripts/bench-online-reference.py; its median ms per frame.
fn run_reference(python: &Path, what: &str, dir: &Path, n: usize) -> Result<f64, String> {
    let script = workspace().join("scripts/bench-online-reference.py");
    let out = Command::new(python)
        .arg(&script)
        .args([what, &dir.display().to_string(), &n.to_string()])
        .output()
        .map_err(|e| format!("{}: {e}", python.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("REF {what} ms_per_frame=")))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .ok_or_else(|| {
            format!(
                "{what}: {}",
                String::from_utf8_lossy(&out.stderr)
                    .lines()
                    .last()
                    .unwrap_or("no output")
            )
        })
}

/// The PyTorch reference (model in the torch venv, MediaPipe in the mediapipe venv) on the same frames.
/// `by_engine`: each engine's (engine, precision) and figures; the fastest is compared first.
fn reference(dir: &Path, n: usize, by_engine: &[((&str, &str), Measured)]) -> References {
    let ours_fps = by_engine.iter().map(|(_, m)| m.fps).fold(0.0, f64::max);
    println!("\n== PyTorch reference (scripts/bench-online-reference.py) ==");
    let Some(torch) = venv_python("EGOPAT3D_REF_VENV", ".cache/torch-venv") else {
        println!(
            "reference NOT run: no torch venv (set EGOPAT3D_REF_VENV to a venv with torch + torchvision, \
                  e.g. one made by scripts/bench-reference.sh)"
        );
        return References::default();
    };
    let has_mp = |p: &Path| {
        Command::new(p)
            .args(["-c", "import mediapipe"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let mediapipe = venv_python("EGOPAT3D_MEDIAPIPE_VENV", ".cache/mediapipe-venv")
        .filter(|p| has_mp(p))
        .or_else(|| has_mp(&torch).then(|| torch.clone()));
    let model_ms = match run_reference(&torch, "model", dir, n) {
        Ok(ms) => ms,
        Err(e) => {
            println!("reference model failed: {e}");
            return References::default();
        }
    };
    let hands_ms = match mediapipe
        .as_deref()
        .map(|p| run_reference(p, "hands", dir, n))
    {
        Some(Ok(ms)) => ms,
        Some(Err(e)) => {
            println!("reference MediaPipe failed ({e}); counted as 0 ms");
            0.0
        }
        None => {
            println!(
                "no venv with mediapipe (EGOPAT3D_MEDIAPIPE_VENV): reference hands counted as 0 ms"
            );
            0.0
        }
    };
    let ref_fps = 1e3 / (model_ms + hands_ms);
    println!(
        "reference: model {model_ms:.1} ms + MediaPipe (fresh detector per frame) {hands_ms:.1} ms = {:.1} ms/frame = {ref_fps:.2} FPS",
        model_ms + hands_ms
    );
    println!(
        "egopat3d {ours_fps:.2} FPS vs reference {ref_fps:.2} FPS: ratio {:.2}x",
        ours_fps / ref_fps
    );
    // Precision against precision: the kernels in f32 vs PyTorch f32, in bf16 vs its bf16 autocast.
    let ours = |precision: &str| kernels_at(by_engine, precision).map(|m| m.fps);
    let mut references = References {
        f32: Some(ref_fps),
        bf16: None,
    };
    if let Some(f32_fps) = ours("f32") {
        println!(
            "f32 vs f32: egopat3d {f32_fps:.2} FPS vs reference {ref_fps:.2} FPS: ratio {:.2}x",
            f32_fps / ref_fps
        );
    }
    match run_reference(&torch, "model_bf16", dir, n) {
        Ok(bf16_ms) => {
            let ref_bf16 = 1e3 / (bf16_ms + hands_ms);
            references.bf16 = Some(ref_bf16);
            println!(
                "reference bf16 (torch.autocast): model {bf16_ms:.1} ms + MediaPipe {hands_ms:.1} ms = {ref_bf16:.2} FPS"
            );
            if let Some(bf16_fps) = ours("bf16") {
                println!(
                    "bf16 vs bf16: egopat3d {bf16_fps:.2} FPS vs reference {ref_bf16:.2} FPS: ratio {:.2}x",
                    bf16_fps / ref_bf16
                );
            }
        }
        Err(e) => println!("reference bf16 failed: {e}"),
    }
    references
}
