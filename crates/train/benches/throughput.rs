//! Throughput of the full-size default model (ConvNeXt-Tiny, D = 1024, G = 5120, 224x224) per
//! device of BENCH_DEVICES (`flex`; e.g. `flex,wgpu:0` with the `wgpu` feature): training clips/s
//! (fwd + bwd + Adam) and streaming inference frames/s at batch 1.
//!
//! Environment: BENCH_BATCH (8), BENCH_FRAMES (frames per training clip; 25 needs ~40 GB of
//! activations, so the default is 2 and clips/s at 25 frames is extrapolated linearly in the
//! frame count), BENCH_STEPS (training steps timed, 2), BENCH_INFER (frames streamed, 10),
//! BENCH_PRESET (egopat3dv2), BENCH_SCALE (unset, or `cpu`).
//! When EGOPAT3D_TORCH_PYTHON names a Python with torch + torchvision, the PyTorch reference
//! (scripts/bench_reference.py) runs on the same shapes in the same process run, on
//! BENCH_TORCH_DEVICE (`cpu`, or `cuda`), at the same scale (the CPU scale's ConvNeXt, D and G).
//! Each step's FLOP (3 forward passes: the backbone's MACs, every other parameter once) is set
//! against this machine's measured f32 FMA peak and GEMM rate (`kernels::limits`).

use std::time::Instant;

use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::Distribution;
use egopat3d_model::backbone::keys::parameter_count;
use egopat3d_model::head::Heads;
use egopat3d_model::loss::ClipTargets;
use egopat3d_runtime::bench::{BenchLine, measure_limits, median, peak_rss_mib};
use egopat3d_runtime::config::{ConfigSources, resolve};
use egopat3d_runtime::model_config::{self, init_model};
use egopat3d_runtime::optimizer::optimizer;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // As the egopat3d binary runs.
    egopat3d_runtime::memory::reuse_freed_memory();
    let (batch, frames, steps, infer) = (
        env("BENCH_BATCH", 8),
        env("BENCH_FRAMES", 2),
        env("BENCH_STEPS", 2),
        env("BENCH_INFER", 10),
    );
    let preset = std::env::var("BENCH_PRESET").unwrap_or_else(|_| "egopat3dv2".into());
    let overlay = std::env::var("BENCH_SCALE").ok();
    let config = resolve(&ConfigSources {
        preset: Some(preset.clone()),
        overlays: overlay.clone().into_iter().collect(),
        ..Default::default()
    })?;
    let size = config.input.size;
    println!(
        "preset {preset}: backbone {}, D = {}, G = {}, input {size}x{size}; threads: {}",
        config.model.backbone,
        config.model.width,
        config.head.bins,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let names = std::env::var("BENCH_DEVICES").unwrap_or_else(|_| "flex".into());
    let mut ours = Vec::new();
    for backend in names.split(',') {
        let device = egopat3d_runtime::device::parse(backend)?;
        let decoder = model_config::head_config(&config).decoder(&device)?;
        // Training: batch x frames clips, full loss, one Adam step each.
        let autodiff = device.clone().autodiff();
        let mut model = init_model(&config, &autodiff)?;
        // FLOP of one frame's forward pass: the backbone's MACs, every other parameter once
        // (Linears and LSTM gates), 2 FLOP a MAC; a training step counts 3 forward passes.
        let backbone_macs = model_config::model_config(&config)?
            .backbone_config()
            .macs(size);
        let other_params = model.parameter_count() - parameter_count(&model.rgb_backbone);
        let step_flops = backbone_macs
            .map(|macs| 3.0 * 2.0 * (macs + other_params as f64) * (batch * frames) as f64);
        let mut optim = optimizer(&config);
        let loss = model_config::loss_config(&config);
        let heads = model_config::heads(&config);
        let mut times = Vec::new();
        for step in 0..=steps {
            let images = Tensor::<5>::random(
                [batch, frames, 3, size, size],
                Distribution::Normal(0.0, 1.0),
                &autodiff,
            );
            let landmarks = Tensor::<3>::random(
                [batch, frames, 42],
                Distribution::Uniform(0.0, 1.0),
                &autodiff,
            );
            let targets = ClipTargets {
                xyz: Tensor::random(
                    [batch, frames, 3],
                    Distribution::Uniform(-0.5, 0.5),
                    &autodiff,
                ),
                hand: Tensor::random(
                    [batch, frames, 2],
                    Distribution::Uniform(0.1, 0.9),
                    &autodiff,
                ),
                lengths: vec![frames; batch],
            };
            let started = Instant::now();
            let mut phases = Vec::new();
            let mut lap = |name: &'static str| -> Result<(), Box<dyn std::error::Error>> {
                device.sync()?;
                phases.push((name, started.elapsed().as_secs_f64()));
                Ok(())
            };
            let output = model.forward_clip(images, landmarks, heads)?;
            let parts = loss.loss(&output, &targets, &decoder)?;
            lap("forward + loss")?;
            let grads = GradientsParams::from_grads(parts.total.backward(), &model);
            lap("backward")?;
            model = optim.step(config.train.lr, model, grads);
            lap("Adam")?;
            let s = started.elapsed().as_secs_f64();
            let split: Vec<String> = phases
                .iter()
                .scan(0.0, |before, &(name, at)| {
                    let part = format!("{name} {:.2}", at - *before);
                    *before = at;
                    Some(part)
                })
                .collect();
            println!(
                "  [{backend}] train step {step}{}: {s:.2} s ({})",
                if step == 0 {
                    " (warm-up, not counted)"
                } else {
                    ""
                },
                split.join(", ")
            );
            if step > 0 {
                times.push(s);
            }
        }
        let step_s = median(times);
        ours.push((backend.to_string(), step_s, peak_rss_mib(), step_flops));
        let clips_per_s = batch as f64 / step_s;
        println!(
            "[{backend}] training, batch {batch} x {frames} frames: {step_s:.2} s/step = {clips_per_s:.3} clips/s; \
             extrapolated to 25-frame clips: {:.4} clips/s ({:.1} s per batch-8 step)",
            clips_per_s * frames as f64 / 25.0,
            step_s * 25.0 / frames as f64 * 8.0 / batch as f64
        );
        drop(optim);
        // Inference: streaming, batch 1, x/y/z heads only.
        let model = model.valid();
        let mut state = None;
        let mut times = Vec::new();
        for t in 0..=infer {
            let image =
                Tensor::<4>::random([1, 3, size, size], Distribution::Normal(0.0, 1.0), &device);
            let landmarks = Tensor::<2>::random([1, 42], Distribution::Uniform(0.0, 1.0), &device);
            let started = Instant::now();
            let (next, output) = model.step(state, image, landmarks, Heads::Target)?;
            let _ = output.position(&decoder).into_data();
            state = Some(next);
            if t > 0 {
                times.push(started.elapsed().as_secs_f64());
            }
        }
        let frame_s = median(times);
        println!(
            "[{backend}] inference, streaming batch 1: {:.1} ms/frame = {:.2} frames/s",
            frame_s * 1e3,
            1.0 / frame_s
        );
    }
    let theirs = reference(batch, frames, steps, infer, size);
    let limits = measure_limits();
    println!("{}", limits.describe());
    // The bench's name says the overlay it ran at (`cpu`: "cpu_scale"), none: "full".
    let scale = overlay.map_or_else(|| "full".to_string(), |o| format!("{o}_scale"));
    for (backend, step_s, rss, step_flops) in ours {
        // A device other than flex is named after it.
        let bench = match backend.as_str() {
            "flex" => format!("train_{scale}"),
            other => format!("train_{scale}_{other}"),
        };
        let mut line = BenchLine::s_per_step(&bench, step_s, theirs);
        line.rss_mib = Some(rss);
        // Of this CPU's measured FMA peak; other devices have their own.
        if let Some(flops) = step_flops.filter(|_| backend == "flex") {
            let rate = flops / step_s;
            println!(
                "[{backend}] training step: {:.0} GFLOP (3 x forward), {:.1} GFLOP/s = {:.1}% of the \
                 measured f32 FMA peak, {:.1}% of the measured {}^3 GEMM",
                flops / 1e9,
                rate / 1e9,
                100.0 * rate / limits.fma_flops,
                100.0 * rate / limits.gemm_flops,
                limits.gemm_size
            );
            // PyTorch's figure against this CPU's peak only when it ran on this CPU.
            let torch_on_cpu = std::env::var("BENCH_TORCH_DEVICE")
                .as_deref()
                .unwrap_or("cpu")
                == "cpu";
            if let Some(t) = theirs.filter(|_| torch_on_cpu) {
                println!(
                    "[torch] training step: {:.1} GFLOP/s = {:.1}% of the measured f32 FMA peak",
                    flops / t / 1e9,
                    100.0 * flops / t / limits.fma_flops
                );
            }
            line.peak_fraction = Some(rate / limits.fma_flops);
        }
        line.print();
    }
    Ok(())
}

/// Runs the PyTorch reference model on the same shapes when a torch Python is named; its
/// training step (s), when it ran.
fn reference(batch: usize, frames: usize, steps: usize, infer: usize, size: usize) -> Option<f64> {
    let Ok(python) = std::env::var("EGOPAT3D_TORCH_PYTHON") else {
        println!(
            "[torch] skipped: set EGOPAT3D_TORCH_PYTHON to a Python with torch + torchvision (scripts/bench-reference.sh makes one)"
        );
        return None;
    };
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/bench_reference.py"
    );
    let output = std::process::Command::new(python)
        .arg(script)
        .args([batch, frames, steps, infer, size].map(|v| v.to_string()))
        .arg(std::env::var("BENCH_TORCH_DEVICE").unwrap_or_else(|_| "cpu".into()))
        .arg(std::env::var("BENCH_SCALE").unwrap_or_else(|_| "full".into()))
        .stderr(std::process::Stdio::inherit())
        .output();
    let text = match output {
        Ok(out) => String::from_utf8_lossy(&out.stdout).into_owned(),
        Err(e) => {
            println!("[torch] could not run {script}: {e}");
            return None;
        }
    };
    print!("{text}");
    // "[torch] training, batch 8 x 25 frames: 0.38 s/step = ..."
    text.lines()
        .find(|l| l.starts_with("[torch] training"))
        .and_then(|l| l.split(": ").nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}
