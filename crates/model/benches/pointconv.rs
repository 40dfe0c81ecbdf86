//! PointConv speed, ms per frame of 8192 points (the reference's shape): the geometry (FPS, kNN,
//! densities) on the CPU kernels and as the reference's tensor formulas on Burn, the backbone's
//! inference forward with each, and a training step (train-mode forward of 2 frames + backward);
//! then the authors' PyTorch `pointconvbackbone` on the same points in the same run, when
//! `EGOPAT3D_TORCH_PYTHON` (a python with torch) and `EGOPAT3DV2_SRC` (a checkout of the
//! authors' repository) are set.
//!
//! Run: `cargo bench -p egopat3d-model --bench pointconv`.

use std::process::Command;

use burn::tensor::{Device, Distribution, Tensor};
use egopat3d_model::pointconv::{Geometry, GeometryEngine, PointConvConfig};

mod common;
use common::median_ms;

/// Points per frame.
const POINTS: usize = 8192;

/// Frames per training step.
const TRAIN_FRAMES: usize = 2;

/// A scene-like cloud: uniform in a 1.6 x 1.0 x 1.2 m box 0.3 m in front of the camera.
fn cloud(frames: usize, device: &Device) -> (Tensor<3>, Tensor<3>) {
    let unit = Tensor::<3>::random([frames, POINTS, 3], Distribution::Uniform(0.0, 1.0), device);
    let scale = Tensor::<1>::from_data([1.6, 1.0, 1.2], device).reshape([1, 1, 3]);
    let shift = Tensor::<1>::from_data([-0.8, -0.5, 0.3], device).reshape([1, 1, 3]);
    let colour = Tensor::random([frames, POINTS, 3], Distribution::Uniform(0.0, 1.0), device);
    (unit * scale + shift, colour)
}

fn main() {
    let device = Device::flex();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "device flex, {threads} hardware threads, {POINTS} points per frame, reference widths"
    );
    let config = PointConvConfig::new();
    let backbone = config.init(&device).expect("reference backbone");
    let (xyz, colour) = cloud(1, &device);
    for engine in [GeometryEngine::Kernels, GeometryEngine::Burn] {
        let ms = median_ms(1, 5, || {
            let g = Geometry::compute(xyz.clone(), &config, engine).expect("geometry");
            drop(g.levels[2].density.clone().into_data());
        });
        println!("geometry ({engine:?}):{:>30.2} ms/frame", ms);
    }
    for engine in [GeometryEngine::Kernels, GeometryEngine::Burn] {
        let config = config.clone().with_geometry(engine);
        let ms = median_ms(1, 5, || {
            let f = backbone
                .forward(xyz.clone(), colour.clone(), &config)
                .expect("forward");
            drop(f.into_data());
        });
        println!(
            "backbone forward, geometry {engine:?}:{:>16.2} ms/frame",
            ms
        );
    }
    let autodiff = device.clone().autodiff();
    let trained = config.init(&autodiff).expect("reference backbone");
    let (xyz2, colour2) = cloud(TRAIN_FRAMES, &device);
    let (xyz2, colour2) = (
        Tensor::<3>::from_data(xyz2.into_data(), &autodiff),
        Tensor::<3>::from_data(colour2.into_data(), &autodiff),
    );
    let ms = median_ms(1, 3, || {
        let f = trained
            .forward(xyz2.clone(), colour2.clone(), &config)
            .expect("forward");
        drop(f.sum().backward());
    });
    println!(
        "training step (fwd + bwd, {TRAIN_FRAMES} frames, kernels):{:>8.2} ms/frame",
        ms / TRAIN_FRAMES as f64
    );
    torch(&xyz, &colour);
}

/// The authors' backbone on the same frame, through their own code.
fn torch(xyz: &Tensor<3>, colour: &Tensor<3>) {
    let (Ok(python), Ok(src)) = (
        std::env::var("EGOPAT3D_TORCH_PYTHON"),
        std::env::var("EGOPAT3DV2_SRC"),
    ) else {
        println!("PyTorch: set EGOPAT3D_TORCH_PYTHON and EGOPAT3DV2_SRC to time the authors' code");
        return;
    };
    let dir = tempfile::tempdir().expect("temporary folder");
    let points = dir.path().join("points.f32");
    let values =
        |t: &Tensor<3>| -> Vec<f32> { t.clone().into_data().try_into_vec::<f32>().expect("f32") };
    let bytes: Vec<u8> = values(xyz)
        .into_iter()
        .chain(values(colour))
        .flat_map(f32::to_le_bytes)
        .collect();
    std::fs::write(&points, bytes).expect("points file");
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/bench-pointconv-torch.py"
    );
    match Command::new(python)
        .arg(script)
        .arg(&src)
        .arg(&points)
        .arg(POINTS.to_string())
        .output()
    {
        Ok(out) if out.status.success() => print!("{}", String::from_utf8_lossy(&out.stdout)),
        Ok(out) => println!(
            "PyTorch run failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => println!("PyTorch run failed to start: {e}"),
    }
}
