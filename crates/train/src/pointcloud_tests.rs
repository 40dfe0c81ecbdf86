//! Training and testing the point-cloud rows (EgoPAT3D_VF, EgoPAT3D, EgoPAT3Dv2_Full) on a
//! synthetic v1 set at a tiny shape: resume gives the straight run's weights, the weights move, the
//! test writes a result folder the evaluator scores, and a v2 set (no point clouds) is refused
//! naming its file.

use std::path::Path;
use std::sync::OnceLock;

use burn::prelude::*;
use egopat3d_data::{Cache, Dataset, Layout, SynthOutput};
use egopat3d_model::network::Network;

use crate::test_support::{assert_close, cpu_config, tiny_set};
use crate::{tester, trainer};
use egopat3d_runtime::checkpoint;
use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::model_config::init_network;

/// The tiny set in the v1 layout (point clouds, IMU), generated once per test process.
fn tiny_v1() -> &'static (tempfile::TempDir, SynthOutput) {
    static SET: OnceLock<(tempfile::TempDir, SynthOutput)> = OnceLock::new();
    SET.get_or_init(|| tiny_set(Layout::V1, 4))
}

/// `preset` at CPU scale, D = 8, 16 bins, 64 points, `epochs` epochs.
fn config(preset: &str, epochs: usize) -> ExperimentConfig {
    config_with(preset, epochs, &[])
}

/// [`config`] with more `--set`s.
fn config_with(preset: &str, epochs: usize, extra: &[&str]) -> ExperimentConfig {
    cpu_config(
        Some(preset),
        &[
            "model.width=8",
            "head.bins=16",
            "train.batch_size=4",
            "pointcloud.points=64",
        ],
        epochs,
        extra,
    )
}

fn train(
    config: &ExperimentConfig,
    dataset: &Dataset,
    out: &Path,
    resume: bool,
) -> trainer::TrainRun {
    let options = trainer::TrainOptions {
        out: out.to_path_buf(),
        resume,
        progress: false,
        ..Default::default()
    };
    let cache = Cache::new(out.join("cache"));
    trainer::train(config, dataset, &cache, &options, &Device::flex()).unwrap()
}

/// (path, bytes) of every tensor of the network.
fn tensors(net: &Network) -> Vec<(String, Vec<u8>)> {
    match net {
        Network::PointCloud(net) => crate::test_support::tensors(net),
        Network::Rgb(net) => crate::test_support::tensors(net),
    }
}

fn find(v: &[(String, Vec<u8>)], name: &str) -> Option<Vec<u8>> {
    v.iter().find(|t| t.0 == name).map(|t| t.1.clone())
}

fn weights(run: &Path, config: &ExperimentConfig) -> Vec<(String, Vec<u8>)> {
    let dir = checkpoint::latest(run).unwrap().unwrap();
    let fresh = init_network(config, &Device::flex()).unwrap();
    tensors(&checkpoint::load_network_weights(&dir, fresh).unwrap())
}

/// Tests the checkpoint in `run` on annotest; the scored result folder's clip count.
fn test_and_score(config: &ExperimentConfig, dataset: &Dataset, run: &Path, results: &Path) {
    let tested = tester::test(
        config,
        dataset,
        &Cache::new(run.join("cache")),
        &tester::TestOptions {
            checkpoint: run.to_path_buf(),
            split: "annotest".into(),
            out: results.to_path_buf(),
            no_post: false,
            overwrite: false,
            progress: false,
            ..Default::default()
        },
        &Device::flex(),
    )
    .unwrap();
    let scored = egopat3d_eval::evaluate_dir(results).unwrap();
    assert_eq!(scored.clips, tested.clips);
    assert!(scored.overall.is_finite() && scored.overall > 0.0);
}

#[test]
fn egopat3d_trains_resumes_to_the_same_weights_and_tests() {
    let (_, set) = tiny_v1();
    let dataset = Dataset::open(&set.source).unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let (straight, split) = (
        scratch.path().join("straight"),
        scratch.path().join("split"),
    );
    let full = train(&config("egopat3d", 2), &dataset, &straight, false);
    train(&config("egopat3d", 1), &dataset, &split, false);
    let resumed = train(&config("egopat3d", 2), &dataset, &split, true);
    assert_eq!(full.metrics.len(), 2);
    // Burn's parallel sums may round in another order from run to run: the losses agree to
    // their last bits, the weights to 1e-5 of each tensor's largest value.
    for (a, b) in full.metrics.iter().zip(&resumed.metrics) {
        assert!((a.train_loss - b.train_loss).abs() <= 1e-9 * a.train_loss);
        assert!((a.val_loss - b.val_loss).abs() <= 1e-9 * a.val_loss);
    }
    let config = config("egopat3d", 2);
    let (a, b) = (weights(&straight, &config), weights(&split, &config));
    assert_close(&a, &b, 1e-5, "resume vs straight through");
    let init = tensors(&init_network(&config, &Device::flex()).unwrap());
    assert!(find(&a, "x.fc2.weight").is_some());
    assert_ne!(find(&init, "x.fc2.weight"), find(&a, "x.fc2.weight"));
    assert!(a.iter().any(|t| t.0.starts_with("mlp_geometry.")));
    test_and_score(&config, &dataset, &split, &scratch.path().join("results"));
}

#[test]
fn egopat3d_vf_trains_without_the_motion_branch_and_tests() {
    let (_, set) = tiny_v1();
    let dataset = Dataset::open(&set.source).unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let run = scratch.path().join("run");
    let config = config("egopat3d_vf", 1);
    train(&config, &dataset, &run, false);
    assert!(
        !weights(&run, &config)
            .iter()
            .any(|t| t.0.starts_with("mlp_geometry."))
    );
    test_and_score(&config, &dataset, &run, &scratch.path().join("results"));
}

#[test]
fn egopat3dv2_full_trains_on_frames_hands_and_points_and_tests_with_post() {
    let (_, set) = tiny_v1();
    let dataset = Dataset::open(&set.source).unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let run = scratch.path().join("run");
    Cache::new(run.join("cache"))
        .fill_landmarks_from_sidecar(&dataset, &set.landmarks, &dataset.splits())
        .unwrap();
    let config = config_with(
        "egopat3dv2_full",
        1,
        &["input.size=32", "hand.source=synthetic"],
    );
    assert!(config.post.enabled && config.loss.hand && config.loss.time);
    train(&config, &dataset, &run, false);
    let (trained, init) = (
        weights(&run, &config),
        tensors(&init_network(&config, &Device::flex()).unwrap()),
    );
    // The fusion reads v ++ h ++ p (3 x 8 inputs, 8 outputs), and every part trained.
    let fusion = find(&trained, "fine.fc1.weight").unwrap();
    assert_eq!(fusion.len(), 3 * 8 * 8 * 4);
    for name in [
        "fine.fc1.weight",
        "hand.fc1.weight",
        "pointcloud.mlp_semantic.fc1.weight",
        "pointcloud.mlp_geometry.fc1.weight",
        "pointcloud.backbone.sa1.linear.weight",
        "handx.fc2.weight",
        "time.fc2.weight",
    ] {
        let now = find(&trained, name).unwrap_or_else(|| panic!("{name} missing"));
        assert_ne!(Some(now), find(&init, name), "{name} did not train");
    }
    test_and_score(&config, &dataset, &run, &scratch.path().join("results"));
    // A stream of frames cannot feed it: the predictor's network refuses it by name.
    let dir = checkpoint::latest(&run).unwrap().unwrap();
    let Network::Rgb(model) =
        checkpoint::load_network_weights(&dir, init_network(&config, &Device::flex()).unwrap())
            .unwrap()
    else {
        panic!("EgoPAT3Dv2_Full is the RGB network with the encoder");
    };
    let err = egopat3d_runtime::InferenceNet::new(&config.inference, model, &Device::flex())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("EgoPAT3Dv2_Full") && err.contains("point cloud"),
        "{err}"
    );
}

#[test]
fn a_set_without_point_clouds_is_refused_naming_its_file() {
    let (dir, set) = tiny_set(Layout::V2, 4);
    let dataset = Dataset::open(&set.source).unwrap();
    let err = trainer::train(
        &config("egopat3d", 1),
        &dataset,
        &Cache::new(dir.path().join("cache")),
        &trainer::TrainOptions {
            out: dir.path().join("run"),
            resume: false,
            progress: false,
            ..Default::default()
        },
        &Device::flex(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("annotation_transformation.hdf5") && err.contains("v1"),
        "{err}"
    );
}
