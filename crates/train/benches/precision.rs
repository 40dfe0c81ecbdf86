//! The accuracy cost of bf16 inference on a trained model, egopat3d's and PyTorch's: the run
//! `egopat3d demo --train` keeps (synth small, CPU scale) tested on a split in f32 and in bf16 by
//! our kernels engine, and by the authors' network in PyTorch (scripts/precision_reference.py: our
//! checkpoint under their keys, the same frames and landmarks, f32 and PyTorch's own bf16,
//! `torch.autocast("cpu", dtype=torch.bfloat16)`). Every system's positions are post-processed,
//! written and scored by the same code (`test_positions`), with and without post-processing. Prints
//! the table (Overall and the stages, cm) and one JSON line, and writes the table and its chart.
//!
//! Environment: EGOPAT3D_BENCH_DEMO (the folder of `egopat3d demo --train --out DIR`; default
//! runs/demo-train/seed-0 in the workspace, where the demo keeps its run), BENCH_PRESET
//! (egopat3dv2), BENCH_SPLIT (annotest), EGOPAT3D_TORCH_PYTHON (a Python with torch + torchvision:
//! scripts/bench-reference.sh makes one; without it, ours alone).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::bridge;
use burn::store::burn_pack::{Bytes, Tensor as PackTensor};
use egopat3d_data::{Cache, Dataset, Layout};
use egopat3d_eval::{
    EvalResult, evaluate_dir, list_clips, markdown_table, read_clip, write_reports,
};
use egopat3d_model::backbone::BackboneName;
use egopat3d_model::hand::LANDMARK_FEATURES;
use egopat3d_model::weights::{export::write_safetensors, export_safetensors, read_state_dict};
use egopat3d_runtime::bench::cpu_description;
use egopat3d_runtime::config::{ExperimentConfig, InferencePrecision};
use egopat3d_runtime::{checkpoint, model_config};
use egopat3d_train::input::ClipLoader;
use egopat3d_train::{TestOptions, test, test_positions};

type BenchResult<T> = Result<T, Box<dyn std::error::Error>>;

/// The trained run, its set and where the bench writes.
struct Demo {
    run: PathBuf,
    config: ExperimentConfig,
    dataset: Dataset,
    cache: Cache,
    split: String,
    out: PathBuf,
}

fn main() -> BenchResult<()> {
    let root = std::env::var("EGOPAT3D_BENCH_DEMO").map_or_else(
        |_| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../runs/demo-train/seed-0"),
        PathBuf::from,
    );
    let preset = std::env::var("BENCH_PRESET").unwrap_or_else(|_| "egopat3dv2".into());
    let run = root.join(&preset);
    let Some(latest) = checkpoint::latest(&run)? else {
        return Err(format!(
            "{}: no checkpoint; train one first with `egopat3d demo --train --out {}` (a few \
             minutes on 2 cores), or point EGOPAT3D_BENCH_DEMO at such a folder",
            run.display(),
            root.display()
        )
        .into());
    };
    let demo = Demo {
        config: checkpoint::saved_config(&latest)?,
        dataset: Dataset::open(&Layout::V2.source_in(&root.join("synth")))?,
        cache: Cache::new(root.join("cache")),
        split: std::env::var("BENCH_SPLIT").unwrap_or_else(|_| "annotest".into()),
        out: run.join("precision"),
        run,
    };
    let device = egopat3d_runtime::device::parse("flex")?;
    println!(
        "{preset} at {}: backbone {}, D = {}, G = {}, input {}; {} on {}",
        demo.run.display(),
        demo.config.model.backbone,
        demo.config.model.width,
        demo.config.head.bins,
        demo.config.input.size,
        demo.split,
        cpu_description()
    );
    let mut rows = Vec::new();
    for (name, precision) in [
        ("f32", InferencePrecision::F32),
        ("bf16", InferencePrecision::Bf16),
    ] {
        let mut config = demo.config.clone();
        config.inference.precision = precision;
        for no_post in [false, true] {
            let out = result_dir(&demo, "egopat3d", name, no_post);
            let options = test_options(&demo, &out, no_post);
            test(&config, &demo.dataset, &demo.cache, &options, &device)?;
            rows.push(score(&out)?);
        }
    }
    match reference(&demo, &device)? {
        Some(positions) => {
            for name in ["f32", "bf16"] {
                for no_post in [false, true] {
                    let out = result_dir(&demo, "pytorch", name, no_post);
                    let options = test_options(&demo, &out, no_post);
                    let given = |index: usize, _: &egopat3d_data::Clip| {
                        Ok(positions[&format!("{name}.{index}")].clone())
                    };
                    test_positions(
                        &demo.config,
                        (&demo.dataset, &demo.cache),
                        &options,
                        given,
                        &device,
                    )?;
                    rows.push(score(&out)?);
                }
            }
        }
        None => println!(
            "[torch] skipped: set EGOPAT3D_TORCH_PYTHON to a Python with torch + torchvision \
             (scripts/bench-reference.sh makes one)"
        ),
    }
    for system in ["egopat3d", "pytorch"] {
        let [f32s, bf16s] = ["f32", "bf16"].map(|p| result_dir(&demo, system, p, true));
        if bf16s.is_dir() {
            let (mean, max) = displacement(&f32s, &bf16s)?;
            println!(
                "{system}: bf16 moves the network's points by {:.2} mm a frame on average, {:.2} mm at most",
                mean * 1e3,
                max * 1e3
            );
        }
    }
    println!("\n{}", markdown_table(&rows));
    let files = write_reports(&rows, &demo.out)?;
    println!(
        "table and chart: {}, {}",
        files.csv.display(),
        files.png.display()
    );
    println!("{}", json_line(&rows));
    Ok(())
}

/// The result folder of one system, precision and post-processing setting.
fn result_dir(demo: &Demo, system: &str, precision: &str, no_post: bool) -> PathBuf {
    let post = if no_post { "network" } else { "post" };
    demo.out.join(format!("{system}-{precision}-{post}"))
}

fn test_options(demo: &Demo, out: &Path, no_post: bool) -> TestOptions {
    TestOptions {
        checkpoint: demo.run.clone(),
        split: demo.split.clone(),
        out: out.to_path_buf(),
        no_post,
        overwrite: true,
        progress: true,
        ..Default::default()
    }
}

/// Mean and largest distance (m) between the points of two result folders of the same clips.
fn displacement(a: &Path, b: &Path) -> BenchResult<(f64, f64)> {
    let (mut sum, mut max, mut frames) = (0.0, 0.0f64, 0);
    for (x, y) in list_clips(a)?.iter().zip(&list_clips(b)?) {
        for (p, q) in read_clip(x)?.0.iter().zip(&read_clip(y)?.0) {
            let d = p
                .iter()
                .zip(q)
                .map(|(u, v)| (u - v).powi(2))
                .sum::<f64>()
                .sqrt();
            (sum, max, frames) = (sum + d, max.max(d), frames + 1);
        }
    }
    Ok((sum / frames.max(1) as f64, max))
}

/// The scored row of a result folder, named for it.
fn score(out: &Path) -> BenchResult<EvalResult> {
    let row = evaluate_dir(out)?;
    println!(
        "{}: Overall {:.2} cm, 100% stage {:.2} cm ({} clips)",
        row.name, row.overall, row.stages[9], row.clips
    );
    Ok(row)
}

/// Runs the authors' network in PyTorch on the split's inputs: clip `i`'s decoded points under
/// `f32.{i}` and `bf16.{i}`; None without EGOPAT3D_TORCH_PYTHON.
fn reference(demo: &Demo, device: &Device) -> BenchResult<Option<BTreeMap<String, Vec<f32>>>> {
    let Ok(python) = std::env::var("EGOPAT3D_TORCH_PYTHON") else {
        return Ok(None);
    };
    let backbone = model_config::model_config(&demo.config)?.backbone;
    let scale = match backbone {
        BackboneName::ConvnextTiny => "full",
        BackboneName::ConvnextMini => "cpu",
        other => return Err(format!(
            "the PyTorch reference has ConvNeXt-Tiny and the CPU-scale ConvNeXt only, not {other:?}"
        )
        .into()),
    };
    let folder = demo.out.join("reference");
    std::fs::create_dir_all(&folder)?;
    let weights = folder.join("weights.safetensors");
    let net = checkpoint::load_network(&demo.run, &demo.config, device)?;
    export_safetensors(&net, backbone, &weights)?;
    let inputs = folder.join("inputs.safetensors");
    write_safetensors(&clip_inputs(demo)?, &inputs)?;
    let outputs = folder.join("positions.safetensors");
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/precision_reference.py"
    );
    let status = std::process::Command::new(&python)
        .arg(script)
        .args([&weights, &inputs, &outputs])
        .args([scale.to_string(), demo.config.head.threshold.to_string()])
        .status()?;
    if !status.success() {
        return Err(format!("{python} {script}: {status}").into());
    }
    let positions = read_state_dict(&outputs)?
        .tensors
        .into_iter()
        .map(|(key, t)| {
            let values = bridge::into_data(t)
                .map_err(|e| format!("{}: {key}: {e}", outputs.display()))?
                .try_into_vec::<f32>()
                .map_err(|e| format!("{}: {key}: {e:?}", outputs.display()))?;
            Ok((key, values))
        })
        .collect::<BenchResult<_>>()?;
    Ok(Some(positions))
}

/// Every clip's network inputs as `test` feeds them: `frames.{i}` [T, 3, S, S] and
/// `landmarks.{i}` [T, 42].
fn clip_inputs(demo: &Demo) -> BenchResult<BTreeMap<String, PackTensor>> {
    let mut loader = ClipLoader::new(&demo.dataset, &demo.cache, &demo.config);
    let size = demo.config.input.size;
    let mut tensors = BTreeMap::new();
    for (i, clip) in demo.dataset.clips(&demo.split)?.clips.iter().enumerate() {
        let sample = loader.load(clip)?;
        let landmarks: Vec<f32> = sample.landmarks.iter().flatten().copied().collect();
        for (name, values, shape) in [
            ("frames", sample.pixels, vec![sample.len, 3, size, size]),
            ("landmarks", landmarks, vec![sample.len, LANDMARK_FEATURES]),
        ] {
            let key = format!("{name}.{i}");
            let bytes = values.iter().flat_map(|v| v.to_le_bytes()).collect();
            let tensor = PackTensor::new(
                key.clone(),
                burn::tensor::DType::F32,
                shape,
                None,
                Bytes::from_bytes_vec(bytes),
            );
            tensors.insert(key, tensor);
        }
    }
    Ok(tensors)
}

/// One JSON line: each row's Overall and 100% stage, cm.
fn json_line(rows: &[EvalResult]) -> String {
    let fields: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "\"{}\": {{\"overall_cm\": {:.4}, \"stage_100_cm\": {:.4}}}",
                r.name, r.overall, r.stages[9]
            )
        })
        .collect();
    format!(
        "{{\"bench\": \"bf16_accuracy\", \"cpu\": \"{}\", {}}}",
        cpu_description(),
        fields.join(", ")
    )
}
