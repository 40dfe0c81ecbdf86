//! Speed of the hand stage on this CPU: the palm and landmark models alone, and the whole graph per
//! frame (static = palm + landmark, tracking = landmark only once a hand is held), on 30 shifted
//! 480x480 crops of zidane.jpg, for each engine: native on 1 thread, native on rayon's global pool,
//! tract (1 thread). When a Python venv with mediapipe 0.10.21 is given ($EGOPAT3D_MEDIAPIPE_VENV,
//! default .cache/mediapipe-venv if present), mp.solutions.hands runs on the same frames, pinned to
//! one core, and its figures are printed alongside. The models alone are timed in Python too when
//! ai-edge-litert (the XNNPACK interpreter MediaPipe uses) is installed in $EGOPAT3D_LITERT
//! (default .cache/litert: `python -m pip install --no-deps --target .cache/litert ai-edge-litert`).
//!
//!     cargo bench -p egopat3d-hands --bench hands
//!
//! With `-- profile`, it prints instead where the native engine's time goes in each model (1
//! thread, fastest of 40 runs per step): the total per operator kind and the slowest steps.

#[path = "../tests/hands/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use egopat3d_hands::{
    Complexity, Engine, EngineOptions, Hands, HandsOptions, Network, load_rgb, model_files,
};
use image::RgbImage;

const FRAMES: u32 = 30;
const ROUNDS: usize = 3;

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn frames(photo: &Path) -> Vec<RgbImage> {
    let img = load_rgb(photo).expect("photo");
    (0..FRAMES)
        .map(|i| image::imageops::crop_imm(&img, 720 + 2 * i, 200 + i, 480, 480).to_image())
        .collect()
}

/// The engines compared, with their labels.
const ENGINES: [(&str, EngineOptions); 3] = [
    (
        "native 1 thread",
        EngineOptions {
            engine: Engine::Native,
            threads: 1,
        },
    ),
    (
        "native pool",
        EngineOptions {
            engine: Engine::Native,
            threads: 0,
        },
    ),
    (
        "tract",
        EngineOptions {
            engine: Engine::Tract,
            threads: 1,
        },
    ),
];

/// Runs `step` for 0.3 s before timing: right after a Python run the VM can run this core slow
/// for ~0.2 s (a fresh graph's first frames then ran up to 8 ms slower).
fn warm_up(mut step: impl FnMut()) {
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < 0.3 {
        step();
    }
}

fn time_model(
    path: &Path,
    kind: &'static str,
    shape: [usize; 4],
    outs: &[usize],
    engine: EngineOptions,
) -> f64 {
    let mut net = Network::load_with(path, kind, shape, outs, engine).expect("model");
    let input: Vec<f32> = (0..shape.iter().product::<usize>())
        .map(|i| (i % 255) as f32 / 255.0)
        .collect();
    warm_up(|| {
        net.run(input.clone()).expect("warm-up");
    });
    median_ms(
        (0..20)
            .map(|_| {
                let t = Instant::now();
                net.run(input.clone()).expect("run");
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

fn time_graph(
    models: &Path,
    complexity: Complexity,
    static_image_mode: bool,
    frames: &[RgbImage],
    engine: EngineOptions,
) -> (f64, usize) {
    let options = HandsOptions {
        static_image_mode,
        model_complexity: complexity,
        ..Default::default()
    };
    let files = model_files(models, complexity).expect("models");
    let mut hands = Hands::with_engine(&files, options, engine).expect("load");
    // The first frames of a fresh graph also touch its buffers for the first time.
    let mut warm = frames.iter().cycle();
    warm_up(|| {
        let frame = warm.next().expect("frames");
        hands.process(frame).expect("warm-up");
    });
    let mut times = Vec::new();
    let mut found = 0;
    for _ in 0..ROUNDS {
        hands.reset();
        for f in frames {
            let t = Instant::now();
            found += hands.process(f).expect("process").len();
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    (median_ms(times), found / ROUNDS)
}

const PYTHON: &str = r#"
import sys, time, glob, json, cv2, statistics, mediapipe as mp
frames = [cv2.cvtColor(cv2.imread(f), cv2.COLOR_BGR2RGB) for f in sorted(glob.glob(sys.argv[1] + "/*.png"))]
out = {}
for c in (1, 0):
    for static in (True, False):
        with mp.solutions.hands.Hands(static_image_mode=static, model_complexity=c) as h:
            h.process(frames[0])
            times, found = [], 0
            for _ in range(int(sys.argv[2])):
                with mp.solutions.hands.Hands(static_image_mode=static, model_complexity=c) as h2:
                    for f in frames:
                        t = time.perf_counter(); r = h2.process(f); times.append((time.perf_counter() - t) * 1e3)
                        found += len(r.multi_hand_landmarks or [])
        out[f"{c}:{static}"] = [statistics.median(times), found // int(sys.argv[2])]
print(json.dumps(out))
"#;

const LITERT: &str = r#"
import sys, time, json, statistics, numpy as np
sys.path.insert(0, sys.argv[1])
from ai_edge_litert.interpreter import Interpreter
out = {}
for path in sys.argv[2:]:
    it = Interpreter(model_path=path, num_threads=1)
    it.allocate_tensors()
    d = it.get_input_details()[0]
    x = (np.arange(np.prod(d["shape"])) % 255 / 255.0).astype(np.float32).reshape(d["shape"])
    it.set_tensor(d["index"], x); it.invoke()
    times = []
    for _ in range(20):
        t = time.perf_counter(); it.set_tensor(d["index"], x); it.invoke(); times.append((time.perf_counter() - t) * 1e3)
    out[path] = statistics.median(times)
print(json.dumps(out))
"#;

fn litert_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("EGOPAT3D_LITERT")
        .map(PathBuf::from)
        .unwrap_or_else(|| common::repo().join(".cache/litert"));
    dir.join("ai_edge_litert").exists().then_some(dir)
}

fn python_venv() -> Option<PathBuf> {
    let venv = std::env::var_os("EGOPAT3D_MEDIAPIPE_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| common::repo().join(".cache/mediapipe-venv"));
    venv.join("bin/python").exists().then_some(venv)
}

/// Runs `script` with `args` on the venv's python, pinned to core 0; its last stdout line as JSON.
fn run_python(venv: &Path, script: &str, args: &[&std::ffi::OsStr]) -> Option<serde_json::Value> {
    let python = venv.join("bin/python");
    let mut cmd = if Command::new("taskset").arg("--version").output().is_ok() {
        let mut c = Command::new("taskset");
        c.arg("-c").arg("0").arg(&python);
        c
    } else {
        Command::new(&python)
    };
    let out = cmd.arg("-c").arg(script).args(args).output().ok()?;
    if !out.status.success() {
        eprintln!(
            "python mediapipe failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last()?).ok()
}

/// mp.solutions.hands on `frames`: "{complexity}:{static}" -> [median ms, hands found].
fn run_mediapipe(venv: &Path, frames: &[RgbImage]) -> Option<serde_json::Value> {
    let dir = tempfile::tempdir().ok()?;
    for (i, f) in frames.iter().enumerate() {
        f.save(dir.path().join(format!("{i:03}.png"))).ok()?;
    }
    let rounds = ROUNDS.to_string();
    run_python(venv, PYTHON, &[dir.path().as_os_str(), rounds.as_ref()])
}

/// The litert interpreter (1 thread) on each model: path -> median ms.
fn run_litert(venv: &Path, litert: &Path, models: &[&Path]) -> Option<serde_json::Value> {
    let args: Vec<&std::ffi::OsStr> = std::iter::once(litert.as_os_str())
        .chain(models.iter().map(|m| m.as_os_str()))
        .collect();
    run_python(venv, LITERT, &args)
}

/// Best of 200 calls of `f`, in milliseconds.
fn best_ms(mut f: impl FnMut()) -> f64 {
    (0..200)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

/// The graph's work outside the models on one frame: the palm letterbox crop, the rotated
/// landmark crop, and decoding + NMS of a real palm output.
fn stages(models: &Path, frame: &RgbImage) {
    use egopat3d_hands::anchors::{PALM_INPUT, palm_anchors};
    use egopat3d_hands::detection::{decode, weighted_nms};
    use egopat3d_hands::warp::{Border, RotatedRect, crop_to_tensor, pad_to_square};
    let (w, h) = (frame.width() as f32, frame.height() as f32);
    let mut letterbox = RotatedRect {
        center_x: w / 2.0,
        center_y: h / 2.0,
        width: w,
        height: h,
        rotation: 0.0,
    };
    pad_to_square(&mut letterbox);
    let rotated = RotatedRect {
        center_x: 0.55 * w,
        center_y: 0.5 * h,
        width: 0.5 * w,
        height: 0.5 * w,
        rotation: 0.4,
    };
    let palm_crop = best_ms(|| {
        crop_to_tensor(frame, &letterbox, PALM_INPUT, Border::Zero).expect("crop");
    });
    let landmark_crop = best_ms(|| {
        crop_to_tensor(frame, &rotated, 224, Border::Replicate).expect("crop");
    });
    let files = model_files(models, Complexity::Full).expect("models");
    let anchors = palm_anchors();
    let shape = [1, PALM_INPUT, PALM_INPUT, 3];
    let mut palm = Network::load_with(&files.palm, "palm", shape, &[2016 * 18, 2016], ENGINES[0].1)
        .expect("model");
    let input = crop_to_tensor(frame, &letterbox, PALM_INPUT, Border::Zero).expect("crop");
    let out = palm.run(input).expect("run");
    let decoding = best_ms(|| {
        weighted_nms(decode(&out[0], &out[1], &anchors, 0.5));
    });
    println!(
        "outside the models (best of 200): palm letterbox crop {palm_crop:.3} ms, rotated 224 crop \
         {landmark_crop:.3} ms, palm decoding + NMS {decoding:.3} ms"
    );
}

/// The per-step profile of every model on the native engine, 1 thread.
fn profile(models: &Path) {
    for c in [Complexity::Full, Complexity::Lite] {
        let files = model_files(models, c).expect("models");
        for (path, kind, side, outs) in [
            (&files.palm, "palm", 192, &[2016 * 18, 2016][..]),
            (&files.landmark, "landmark", 224, &[63, 1, 1, 63][..]),
        ] {
            let shape = [1, side, side, 3];
            let mut net = Network::load_with(path, kind, shape, outs, ENGINES[0].1).expect("model");
            let input: Vec<f32> = (0..side * side * 3)
                .map(|i| (i % 255) as f32 / 255.0)
                .collect();
            let steps = net.profile(&input, 40).expect("native engine");
            let total: f64 = steps.iter().map(|s| s.1).sum();
            println!(
                "{} {kind}: {total:.2} ms over {} steps",
                c.name(),
                steps.len()
            );
            let mut kinds: Vec<(String, f64, usize)> = Vec::new();
            for (label, ms) in &steps {
                let op = label.split(' ').next().unwrap_or_default().to_string();
                match kinds.iter_mut().find(|k| k.0 == op) {
                    Some(k) => {
                        k.1 += ms;
                        k.2 += 1;
                    }
                    None => kinds.push((op, *ms, 1)),
                }
            }
            kinds.sort_by(|a, b| b.1.total_cmp(&a.1));
            for (op, ms, n) in kinds {
                println!("  {op:18} {ms:6.2} ms in {n} steps");
            }
            let mut slowest = steps.clone();
            slowest.sort_by(|a, b| b.1.total_cmp(&a.1));
            for (label, ms) in
                slowest
                    .iter()
                    .take(if std::env::var_os("EGOPAT3D_PROFILE_ALL").is_some() {
                        usize::MAX
                    } else {
                        12
                    })
            {
                println!("    {ms:6.3} {label}");
            }
        }
    }
}

fn main() {
    let (models, photo) = common::setup();
    if std::env::args().any(|a| a == "profile") {
        stages(models, &frames(photo)[0]);
        profile(models);
        return;
    }
    let frames = frames(photo);
    println!(
        "egopat3d-hands on {} frames of 480x480, median ms ({} rayon threads in the pool)",
        frames.len(),
        rayon::current_num_threads()
    );
    let venv = python_venv();
    for c in [Complexity::Full, Complexity::Lite] {
        let files = model_files(models, c).expect("models");
        let litert = venv
            .as_ref()
            .zip(litert_dir())
            .and_then(|(v, l)| run_litert(v, &l, &[&files.palm, &files.landmark]));
        let litert_ms = |p: &Path| {
            litert
                .as_ref()
                .and_then(|t| t.get(p.to_string_lossy().as_ref()))
                .and_then(|v| v.as_f64())
                .map_or("not run".to_string(), |ms| format!("{ms:6.2}"))
        };
        println!(
            "  {:4} {:16} palm model {}   landmark model {}",
            c.name(),
            "python litert",
            litert_ms(&files.palm),
            litert_ms(&files.landmark)
        );
        for (label, engine) in ENGINES {
            let palm = time_model(
                &files.palm,
                "palm",
                [1, 192, 192, 3],
                &[2016 * 18, 2016],
                engine,
            );
            let lm = time_model(
                &files.landmark,
                "landmark",
                [1, 224, 224, 3],
                &[63, 1, 1, 63],
                engine,
            );
            println!(
                "  {:4} {label:16} palm model {palm:6.2}   landmark model {lm:6.2}",
                c.name()
            );
        }
    }
    let python = venv.as_ref().and_then(|v| run_mediapipe(v, &frames));
    for c in [Complexity::Full, Complexity::Lite] {
        for static_mode in [true, false] {
            let mode = if static_mode { "static" } else { "track" };
            for (label, engine) in ENGINES {
                let (ms, found) = time_graph(models, c, static_mode, &frames, engine);
                println!(
                    "  {:4} {mode:6} {label:16} {ms:6.2} ms/frame ({found} hands)",
                    c.name()
                );
            }
            let key = format!(
                "{}:{}",
                if c == Complexity::Full { 1 } else { 0 },
                if static_mode { "True" } else { "False" }
            );
            let py = python
                .as_ref()
                .and_then(|p| p.get(&key))
                .map_or("not run".to_string(), |v| {
                    format!(
                        "{:6.2} ms/frame ({} hands)",
                        v[0].as_f64().unwrap_or(f64::NAN),
                        v[1]
                    )
                });
            println!("  {:4} {mode:6} {:16} {py}", c.name(), "python mediapipe");
        }
    }
}
