//! Tests of training on the synth tiny set: resume is bit-identical, checkpoints are complete,
//! and a test run writes a result folder that the evaluator scores.

use std::collections::HashMap;
use std::path::Path;

use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_eval::{evaluate_dir, list_clips, read_clip};

use crate::test_support::{assert_close, tensors, tiny, tiny_config};
use crate::tester::{TestOptions, test, test_positions};
use crate::{TrainError, trainer};
use egopat3d_runtime::checkpoint;
use egopat3d_runtime::config::ExperimentConfig;

/// The default preset at tiny width on the tiny set, `epochs` epochs.
fn config(epochs: usize) -> ExperimentConfig {
    tiny_config(epochs, &[])
}

fn run(config: &ExperimentConfig, out: &Path, resume: bool) -> trainer::TrainRun {
    let (dir, set) = tiny();
    let dataset = Dataset::open(&set.source).unwrap();
    let cache = Cache::new(dir.path().join("cache"));
    let options = trainer::TrainOptions {
        out: out.to_path_buf(),
        resume,
        progress: false,
        ..Default::default()
    };
    trainer::train(config, &dataset, &cache, &options, &Device::flex()).unwrap()
}

/// Every tensor of a checkpoint's model, by path.
fn weights(run: &Path, config: &ExperimentConfig) -> Vec<(String, Vec<u8>)> {
    let dir = checkpoint::latest(run).unwrap().unwrap();
    let model = checkpoint::load_model(
        &dir,
        egopat3d_runtime::model_config::init_model(config, &Device::flex()).unwrap(),
    )
    .unwrap();
    tensors(&model)
}

#[test]
fn two_epochs_equal_one_plus_resume_plus_one_weight_for_weight() {
    let scratch = tempfile::tempdir().unwrap();
    let (straight, split) = (
        scratch.path().join("straight"),
        scratch.path().join("split"),
    );
    let full = run(&config(2), &straight, false);
    run(&config(1), &split, false);
    // A second start without --resume refuses to overwrite the run.
    let (dir, set) = tiny();
    let again = trainer::train(
        &config(2),
        &Dataset::open(&set.source).unwrap(),
        &Cache::new(dir.path().join("cache")),
        &trainer::TrainOptions {
            out: split.clone(),
            resume: false,
            progress: false,
            ..Default::default()
        },
        &Device::flex(),
    );
    assert!(again.is_err());
    let resumed = run(&config(2), &split, true);

    assert_eq!(full.metrics.len(), 2);
    assert_eq!(
        resumed.metrics,
        full.metrics
            .iter()
            .cloned()
            .map(|mut m| {
                m.seconds = resumed.metrics[m.epoch - 1].seconds;
                m
            })
            .collect::<Vec<_>>()
    );
    let (a, b) = (weights(&straight, &config(2)), weights(&split, &config(2)));
    assert!(a.len() > 20, "{} tensors", a.len());
    assert_eq!(
        a.iter().map(|t| &t.0).collect::<Vec<_>>(),
        b.iter().map(|t| &t.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs");
    }
    // Training moved the weights away from the initialization.
    let fresh = egopat3d_runtime::model_config::init_model(&config(2), &Device::flex()).unwrap();
    let init = tensors(&fresh);
    let name = "x.fc2.weight";
    let find = |v: &[(String, Vec<u8>)]| v.iter().find(|t| t.0 == name).map(|t| t.1.clone());
    assert!(find(&a).is_some());
    assert_ne!(find(&init), find(&a), "{name} did not train");
    // Only the newest checkpoint is kept, and it is complete; beside it the best epoch's.
    let mut kept: Vec<_> = std::fs::read_dir(split.join(checkpoint::CHECKPOINTS))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    kept.sort();
    assert_eq!(kept, [checkpoint::BEST, "epoch-002"]);
    let newest = checkpoint::latest(&split).unwrap().unwrap();
    let lowest = (0..2)
        .min_by(|&a, &b| {
            full.metrics[a]
                .val_loss
                .total_cmp(&full.metrics[b].val_loss)
        })
        .unwrap();
    let best = checkpoint::best_dir(&split);
    let state = checkpoint::read_state(&best).unwrap();
    assert_eq!(state.epochs_done, lowest + 1, "{:?}", full.metrics);
    // (as JSON read back: to rounding)
    assert_eq!(state.metrics.len(), lowest + 1);
    for (kept, ran) in state.metrics.iter().zip(&resumed.metrics) {
        assert_eq!(kept.epoch, ran.epoch);
        assert!((kept.val_loss - ran.val_loss).abs() <= 1e-12 * ran.val_loss.abs());
    }
    assert!(!best.join(checkpoint::OPTIMIZER_FILE).exists());
    assert!(best.join(checkpoint::MODEL_FILE).is_file());
    // a run folder stands for its best epoch; with train.select = "last", for its last
    assert_eq!(checkpoint::locate(&split).unwrap(), best);
    let last = scratch.path().join("last");
    run(&tiny_config(1, &["train.select=\"last\""]), &last, false);
    assert!(!checkpoint::best_dir(&last).exists());
    assert_eq!(
        checkpoint::locate(&last).unwrap(),
        checkpoint::latest(&last).unwrap().unwrap()
    );
    for f in [
        checkpoint::MODEL_FILE,
        checkpoint::OPTIMIZER_FILE,
        checkpoint::STATE_FILE,
        egopat3d_runtime::config::SAVED_CONFIG,
    ] {
        assert!(newest.join(f).is_file(), "{f}");
    }
    // the run's config records the device it trained on
    let saved = checkpoint::saved_config(&newest).unwrap();
    assert_eq!(
        saved.train.device,
        Some(format!("{:?}", Device::flex())),
        "{}",
        saved.to_toml()
    );
    let log = std::fs::read_to_string(split.join(egopat3d_runtime::metrics::METRICS_FILE)).unwrap();
    assert_eq!(log.lines().count(), 2);

    // Testing the checkpoint writes a result folder the evaluator scores, with the config beside it.
    let results = scratch.path().join("results");
    let tested = crate::tester::test(
        &config(2),
        &Dataset::open(&set.source).unwrap(),
        &Cache::new(dir.path().join("cache")),
        &crate::tester::TestOptions {
            checkpoint: split.clone(),
            split: "annotest".into(),
            out: results.clone(),
            no_post: false,
            overwrite: false,
            progress: false,
            ..Default::default()
        },
        &Device::flex(),
    )
    .unwrap();
    let scored = egopat3d_eval::evaluate_dir(&results).unwrap();
    assert_eq!(scored.clips, tested.clips);
    assert!(scored.overall.is_finite() && scored.overall > 0.0);
    assert!(
        results
            .join(egopat3d_runtime::config::SAVED_CONFIG)
            .is_file()
    );
    given_positions_are_tested_as_the_network_s(&split, &results);
}

/// Another system's positions (`test_positions`) go through `test`'s post-processing and result
/// folder: the checkpoint's own positions (a run without post-processing) given back reproduce
/// `tested`, the folder of `test` with post-processing; a clip's positions must cover its frames.
fn given_positions_are_tested_as_the_network_s(checkpoint: &Path, tested: &Path) {
    let (dir, set) = tiny();
    let dataset = Dataset::open(&set.source).unwrap();
    let cache = Cache::new(dir.path().join("cache"));
    let scratch = tempfile::tempdir().unwrap();
    let options = |out: &Path, no_post: bool| TestOptions {
        checkpoint: checkpoint.to_path_buf(),
        split: "annotest".into(),
        out: out.to_path_buf(),
        no_post,
        ..Default::default()
    };
    let network = scratch.path().join("network");
    test(
        &config(2),
        &dataset,
        &cache,
        &options(&network, true),
        &Device::flex(),
    )
    .unwrap();
    let positions: HashMap<_, Vec<f32>> = list_clips(&network)
        .unwrap()
        .iter()
        .map(|c| {
            let points = read_clip(c).unwrap().0;
            let key = (c.scene.clone(), c.recording.clone(), c.start);
            (key, points.iter().flatten().map(|&v| v as f32).collect())
        })
        .collect();
    let given = scratch.path().join("given");
    let mut asked = 0;
    test_positions(
        &config(2),
        (&dataset, &cache),
        &options(&given, false),
        |_, clip: &Clip| {
            asked += 1;
            Ok(positions[&(clip.scene.clone(), clip.recording.clone(), clip.start)].clone())
        },
        &Device::flex(),
    )
    .unwrap();
    assert_eq!(asked, positions.len());
    let (ours, theirs) = (evaluate_dir(tested).unwrap(), evaluate_dir(&given).unwrap());
    assert_eq!(ours.clips, theirs.clips);
    // (post-processing moved the points: the comparison sees whether it ran)
    assert_ne!(ours.stages, evaluate_dir(&network).unwrap().stages);
    for (a, b) in ours.stages.iter().zip(&theirs.stages) {
        // the result files' rounding, through post-processing
        assert!(
            (a - b).abs() <= 1e-3,
            "{:?} vs {:?}",
            ours.stages,
            theirs.stages
        );
    }
    let short = test_positions(
        &config(2),
        (&dataset, &cache),
        &options(&scratch.path().join("short"), true),
        |_, _: &Clip| Ok(vec![0.0; 3]),
        &Device::flex(),
    )
    .unwrap_err();
    assert!(
        matches!(short, TrainError::PositionCount { got: 3, .. }),
        "{short}"
    );
}

#[test]
fn two_devices_equal_one_device_accumulating_two_micro_batches() {
    let scratch = tempfile::tempdir().unwrap();
    let micro = "train.batch_size=2";
    let accumulated = tiny_config(2, &[micro, "train.accumulate=2"]);
    let devices = tiny_config(2, &[micro, "train.devices=[\"flex\", \"flex\"]"]);
    let plain = tiny_config(2, &[micro]);
    let runs = [&accumulated, &devices, &plain].map(|c| {
        let out = scratch.path().join(format!(
            "{}",
            c.train.micro_batches() * 10 + c.train.devices.len()
        ));
        (run(c, &out, false), weights(&out, c))
    });
    let [(a, wa), (d, wd), (p, wp)] = &runs;
    // Both take 4 clips a step as two micro-batches of 2 (the last step of an epoch may be short).
    let steps: usize = a.metrics.iter().map(|m| m.clips.div_ceil(4)).sum();
    assert!(steps >= 3, "{steps} steps");
    for (x, y) in a.metrics.iter().zip(&d.metrics) {
        assert_eq!(x.clips, y.clips);
        assert!((x.train_loss - y.train_loss).abs() <= 1e-9 * x.train_loss);
        assert!((x.val_loss - y.val_loss).abs() <= 1e-9 * x.val_loss);
    }
    let worst = assert_close(wa, wd, 1e-5, "2 devices vs accumulate = 2");
    // Accumulating changed the steps: plain steps of 2 clips end elsewhere.
    assert_eq!(p.metrics[0].clips, a.metrics[0].clips);
    assert!(wa.iter().zip(wp).any(|(x, y)| x.1 != y.1));
    // Two devices resume as one does: one epoch, then --resume (with other device names) to two.
    let split = scratch.path().join("devices-split");
    run(
        &tiny_config(1, &[micro, "train.devices=[\"flex\", \"flex\"]"]),
        &split,
        false,
    );
    let renamed = tiny_config(2, &[micro, "train.devices=[\"flex:0\", \"flex\"]"]);
    let resumed = run(&renamed, &split, true);
    assert_eq!(resumed.metrics.len(), 2);
    assert_close(&weights(&split, &renamed), wd, 1e-5, "2 devices resumed");
    eprintln!(
        "2 devices = accumulate 2: {steps} steps over 2 epochs, train loss {:.6} vs {:.6}, \
         weights within {worst:.1e} of each tensor's largest",
        a.metrics[1].train_loss, d.metrics[1].train_loss
    );
}
