//! Parity with the PyTorch reference: the authors' checkpoint of a reduced `Baseline_RGB`
//! (fixtures from scripts/make-parity-fixtures.py) loads through the real import path and gives
//! PyTorch's head scores, decodings, post-processed points and training loss; the same for a
//! reduced point-cloud `Baseline` (scripts/make-pointconv-fixtures.py, the authors' own modules).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::bridge;
use egopat3d_model::backbone::{BackboneConfig, BackboneName};
use egopat3d_model::head::{HeadConfig, Heads};
use egopat3d_model::loss::{ClipTargets, LossConfig};
use egopat3d_model::model::{Egopat3dNet, ModelConfig};
use egopat3d_model::output::ClipOutput;
use egopat3d_model::pointcloud::{PointClip, PointCloudModelConfig, PointCloudNet};
use egopat3d_model::pointconv::{GeometryEngine, GlobalLevelConfig, LevelConfig, PointConvConfig};
use egopat3d_model::post::PostConfig;
use egopat3d_model::weights::{
    WeightsError, export::write_safetensors, export_safetensors, inspect_file,
    load_authors_checkpoint, load_authors_pointcloud_checkpoint, load_torchvision_backbone,
    read_state_dict,
};

const D: usize = 16;
const G: usize = 64;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn checkpoint() -> PathBuf {
    fixture("authors_mini.pth")
}

fn model() -> ModelConfig {
    ModelConfig::new()
        .with_backbone(BackboneName::ConvnextMini)
        .with_width(D)
}

fn head() -> HeadConfig {
    HeadConfig::new().with_bins(G)
}

/// The reference inputs and outputs, by name.
struct Io(BTreeMap<String, TensorData>);

impl Io {
    fn load() -> Self {
        Self::load_from("authors_mini_io.safetensors")
    }

    fn load_from(name: &str) -> Self {
        let dict = read_state_dict(&fixture(name)).unwrap();
        Io(dict
            .tensors
            .into_iter()
            .map(|(k, t)| (k, bridge::into_data(t).unwrap()))
            .collect())
    }

    fn tensor<const R: usize>(&self, name: &str, device: &Device) -> Tensor<R> {
        Tensor::from_data(self.0[name].clone(), device)
    }

    fn f64s(&self, name: &str) -> Vec<f64> {
        self.0[name].try_to_vec::<f64>().unwrap()
    }

    fn lengths(&self) -> Vec<usize> {
        let lengths = self.0["lengths"].try_to_vec::<i64>().unwrap();
        lengths.into_iter().map(|n| n as usize).collect()
    }

    fn forward(&self, net: &Egopat3dNet, device: &Device) -> ClipOutput {
        net.forward_clip(
            self.tensor("images", device),
            self.tensor("landmarks", device),
            Heads::TargetHandTime,
        )
        .unwrap()
    }
}

fn heads(out: &ClipOutput) -> [Tensor<3>; 6] {
    [
        out.x.clone(),
        out.y.clone(),
        out.z.clone(),
        out.hand_x.clone().unwrap(),
        out.hand_y.clone().unwrap(),
        out.time.clone().unwrap(),
    ]
}

fn max_diff<const R: usize>(a: Tensor<R>, b: Tensor<R>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

fn loss(io: &Io, out: &ClipOutput, device: &Device) -> f64 {
    let targets = ClipTargets {
        xyz: io.tensor("target", device),
        hand: io.tensor("hand", device),
        lengths: io.lengths(),
    };
    let decoder = head().decoder(device).unwrap();
    let parts = LossConfig::new().loss(out, &targets, &decoder).unwrap();
    f64::from(parts.total.into_scalar::<f32>())
}

fn reference_loss(io: &Io, name: &str) -> f64 {
    f64::from(io.0[name].try_to_vec::<f32>().unwrap()[0])
}

#[test]
fn authors_checkpoint_gives_the_reference_scores_decodings_and_loss() {
    let device = Device::flex();
    let io = Io::load();
    let net = load_authors_checkpoint(&checkpoint(), &model(), &head(), &device).unwrap();
    let out = io.forward(&net, &device);
    let scores: Tensor<4> = io.tensor("scores", &device); // [B, T, 6, G]
    let decoded: Tensor<3> = io.tensor("decoded", &device); // [B, T, 6]
    let decoder = head().decoder(&device).unwrap();
    for (k, ours) in heads(&out).into_iter().enumerate() {
        let theirs = scores.clone().narrow(2, k, 1).squeeze_dim::<3>(2);
        let diff = max_diff(ours.clone(), theirs);
        println!("head {k}: max |score - torch| = {diff:e}");
        assert!(diff < 1e-4, "head {k}: {diff}");
        let value = decoder.decode(ours);
        let diff = max_diff(value, decoded.clone().narrow(2, k, 1).squeeze_dim::<2>(2));
        println!("head {k}: max |decoded - torch| = {diff:e}");
        assert!(diff < 1e-4, "head {k} decoded: {diff}");
    }
    let (ours, theirs) = (loss(&io, &out, &device), reference_loss(&io, "loss_eval"));
    println!("loss (eval-mode outputs): {ours} vs torch {theirs}");
    assert!(
        (ours - theirs).abs() <= 1e-5 * theirs.abs(),
        "{ours} vs {theirs}"
    );
}

#[test]
fn training_mode_loss_uses_the_batch_statistics_like_torch() {
    let device = Device::flex().autodiff();
    let io = Io::load();
    let net = load_authors_checkpoint(&checkpoint(), &model(), &head(), &device).unwrap();
    let out = io.forward(&net, &device);
    let (ours, theirs) = (loss(&io, &out, &device), reference_loss(&io, "loss_train"));
    println!("loss (train-mode outputs): {ours} vs torch {theirs}");
    assert!(
        (ours - theirs).abs() <= 1e-5 * theirs.abs(),
        "{ours} vs {theirs}"
    );
}

#[test]
fn post_processing_matches_the_reference_in_both_modes() {
    let io = Io::load();
    let decoded = io.0["decoded"].try_to_vec::<f32>().unwrap();
    let hands = io.0["hand"].try_to_vec::<f32>().unwrap();
    let frames = io.0["decoded"].shape()[1];
    for (i, n) in io.lengths().into_iter().enumerate() {
        let points: Vec<[f64; 3]> = (0..n)
            .map(|t| {
                let p = &decoded[(i * frames + t) * 6..];
                [p[0], p[1], p[2]].map(f64::from)
            })
            .collect();
        let hand: Vec<[f64; 2]> = (0..n)
            .map(|t| {
                let h = &hands[(i * frames + t) * 2..];
                [h[0], h[1]].map(f64::from)
            })
            .collect();
        for (config, name) in [
            (PostConfig::new(), format!("post_{i}")),
            (
                PostConfig::new().with_integer_pixels(true),
                format!("post_reference_{i}"),
            ),
        ] {
            let ours: Vec<f64> = config.apply(&points, &hand, &[]).concat();
            let theirs = io.f64s(&name);
            let diff = ours
                .iter()
                .zip(&theirs)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            println!("{name}: max diff {diff:e}");
            assert_eq!(ours.len(), theirs.len());
            assert!(diff < 1e-9, "{name}: {diff}");
        }
        // The fixture's clip 0 is long enough for blending to change some point.
        if i == 0 {
            let raw: Vec<f64> = PostConfig::new()
                .with_enabled(false)
                .apply(&points, &hand, &[])
                .concat();
            let post = io.f64s("post_0");
            assert!(raw.iter().zip(&post).any(|(a, b)| (a - b).abs() > 1e-6));
        }
    }
}

#[test]
fn export_writes_the_authors_state_dict_back() {
    let device = Device::flex();
    let net = load_authors_checkpoint(&checkpoint(), &model(), &head(), &device).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("exported.safetensors");
    let summary = export_safetensors(&net, BackboneName::ConvnextMini, &out).unwrap();
    let theirs = read_state_dict(&checkpoint()).unwrap();
    let theirs: BTreeMap<String, _> = theirs
        .model_tensors()
        .into_iter()
        .map(|(_, k, t)| (k, t))
        .collect();
    let ours = read_state_dict(&out).unwrap().tensors;
    assert_eq!(summary.tensors, theirs.len());
    assert_eq!(
        ours.keys().collect::<Vec<_>>(),
        theirs.keys().collect::<Vec<_>>()
    );
    for (key, t) in &theirs {
        let o = &ours[key];
        assert_eq!(o.shape, t.shape, "{key}");
        assert_eq!(o.dtype, t.dtype, "{key}");
        if !key.ends_with("num_batches_tracked") {
            assert_eq!(
                o.to_bytes().unwrap().to_vec(),
                t.to_bytes().unwrap().to_vec(),
                "{key}"
            );
        }
    }
}

#[test]
fn ddp_and_compile_prefixes_and_safetensors_load_the_same_model() {
    let device = Device::flex();
    let io = Io::load();
    let dict = read_state_dict(&checkpoint()).unwrap();
    let prefixed: BTreeMap<String, _> = dict
        .model_tensors()
        .into_iter()
        .map(|(_, key, mut t)| {
            t.name = format!("module._orig_mod.{key}");
            (t.name.clone(), t)
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("wrapped.safetensors");
    write_safetensors(&prefixed, &file).unwrap();
    let a = load_authors_checkpoint(&checkpoint(), &model(), &head(), &device).unwrap();
    let b = load_authors_checkpoint(&file, &model(), &head(), &device).unwrap();
    assert_eq!(
        max_diff(io.forward(&a, &device).x, io.forward(&b, &device).x),
        0.0
    );
}

#[test]
fn a_checkpoint_of_another_shape_lists_what_does_not_fit() {
    let device = Device::flex();
    let err = load_authors_checkpoint(&checkpoint(), &model().with_width(8), &head(), &device)
        .unwrap_err();
    let WeightsError::Mismatch { mismatch, .. } = &err else {
        panic!("{err}")
    };
    assert!(mismatch.missing.is_empty() && mismatch.unexpected.is_empty());
    assert!(
        mismatch
            .misshaped
            .iter()
            .any(|m| m.starts_with("model_state_dict.x.3.weight (ours: x.fc2.weight)")),
        "{err}"
    );
    let err = load_authors_checkpoint(
        &checkpoint(),
        &model().with_hand_input(false).with_heads(Heads::Target),
        &head(),
        &device,
    )
    .unwrap_err();
    let text = err.to_string();
    assert!(text.contains("unexpected") && text.contains("model_state_dict.hand.0.weight"));
    assert!(text.contains("model_state_dict.time.1.running_var (ours: time.norm.running_var)"));
    // A whole-model file is no torchvision backbone: every backbone key is missing.
    let config = BackboneConfig::new(BackboneName::ConvnextMini, D, false);
    let err = load_torchvision_backbone(&checkpoint(), &config, &device).unwrap_err();
    assert!(err.to_string().contains("missing") && err.to_string().contains("stem.conv.weight"));
    let err = load_authors_checkpoint(&fixture("none.pth"), &model(), &head(), &device);
    assert!(matches!(err, Err(WeightsError::Read { .. })));
}

#[test]
fn inspect_maps_every_model_key_and_explains_the_rest() {
    let report = inspect_file(&checkpoint()).unwrap();
    let find = |key: &str| report.keys.iter().find(|k| k.key == key).unwrap();
    let lstm = find("model_state_dict.temporalnet.weight_ih_l1");
    assert_eq!(lstm.shape, vec![4 * D, D]);
    assert_eq!(lstm.dtype, "F32");
    assert_eq!(
        lstm.maps_to.as_ref().unwrap()[2],
        "temporalnet.layers.1.cell_gate.input_transform.weight"
    );
    assert_eq!(
        find("model_state_dict.rgb_backbone.features.3.0.block.3.weight").maps_to,
        Ok(vec!["rgb_backbone.stages.1.0.pwconv1.weight".to_string()])
    );
    assert!(
        find("model_state_dict.fine.1.num_batches_tracked")
            .maps_to
            .is_err()
    );
    let unmapped = report
        .keys
        .iter()
        .filter(|k| k.key.starts_with("model_state_dict."))
        .filter(|k| !k.key.ends_with("num_batches_tracked"))
        .filter(|k| k.maps_to.is_err())
        .count();
    assert_eq!(unmapped, 0);
}

// ---------------------------------------------------------------------------------------------
// The point-cloud Baseline (EgoPAT3D with motion), reduced: D = 16, G = 64.

fn pointcloud_model(engine: GeometryEngine) -> PointCloudModelConfig {
    PointCloudModelConfig::new().with_pointconv(
        PointConvConfig::new()
            .with_sa1(LevelConfig::new(64, 16, vec![16, 16, 32], 0.1))
            .with_sa2(LevelConfig::new(16, 8, vec![32, 32, 32], 0.2))
            .with_sa3(GlobalLevelConfig::new(vec![32, 32, D], 0.4))
            .with_geometry(engine),
    )
}

fn pointcloud_outputs(io: &Io, config: &PointCloudModelConfig, device: &Device) -> ClipOutput {
    let net: PointCloudNet = load_authors_pointcloud_checkpoint(
        &fixture("authors_pointconv.pth"),
        config,
        &head(),
        device,
    )
    .unwrap();
    let clip = PointClip {
        xyz: io.tensor("xyz", device),
        colour: io.tensor("colour", device),
        motion: Some(io.tensor("motion", device)),
    };
    net.forward_clip(&clip, &config.pointconv).unwrap()
}

fn ori_loss(io: &Io, out: &ClipOutput, device: &Device) -> f64 {
    let [b, t, _] = out.x.dims();
    let targets = ClipTargets {
        xyz: io.tensor("target", device),
        hand: Tensor::zeros([b, t, 2], device),
        lengths: io.lengths(),
    };
    let decoder = head().decoder(device).unwrap();
    let config = LossConfig::new().with_kind(egopat3d_model::loss::LossKind::Ori);
    f64::from(
        config
            .loss(out, &targets, &decoder)
            .unwrap()
            .total
            .into_scalar::<f32>(),
    )
}

#[test]
fn authors_pointcloud_checkpoint_gives_the_reference_positions_and_loss() {
    let device = Device::flex();
    let io = Io::load_from("authors_pointconv_io.safetensors");
    let decoded: Tensor<3> = io.tensor("decoded", &device); // [B, T, 3]
    let decoder = head().decoder(&device).unwrap();
    for engine in [GeometryEngine::Kernels, GeometryEngine::Burn] {
        let out = pointcloud_outputs(&io, &pointcloud_model(engine), &device);
        let position = out.position(&decoder);
        let lengths = io.lengths();
        let mut worst = 0.0f32;
        for (i, &n) in lengths.iter().enumerate() {
            let ours = position.clone().narrow(0, i, 1).narrow(1, 0, n);
            let theirs = decoded.clone().narrow(0, i, 1).narrow(1, 0, n);
            worst = worst.max(max_diff(ours, theirs));
        }
        println!("{engine:?} geometry: max |position - torch| = {worst:e} m");
        assert!(worst < 1e-4, "{engine:?}: {worst}");
        let (ours, theirs) = (
            ori_loss(&io, &out, &device),
            reference_loss(&io, "loss_eval"),
        );
        let rel = (ours - theirs).abs() / theirs.abs();
        println!("{engine:?} geometry: Ori loss {ours} vs torch {theirs} (rel {rel:e})");
        assert!(rel <= 1e-5, "{ours} vs {theirs}");
    }
}

#[test]
fn pointcloud_training_mode_loss_uses_per_frame_batch_statistics_like_torch() {
    let device = Device::flex().autodiff();
    let io = Io::load_from("authors_pointconv_io.safetensors");
    let out = pointcloud_outputs(&io, &pointcloud_model(GeometryEngine::Kernels), &device);
    let (ours, theirs) = (
        ori_loss(&io, &out, &device),
        reference_loss(&io, "loss_train"),
    );
    println!("pointcloud train-mode Ori loss {ours} vs torch {theirs}");
    assert!(
        (ours - theirs).abs() <= 1e-5 * theirs.abs(),
        "{ours} vs {theirs}"
    );
}

#[test]
fn a_pointcloud_checkpoint_without_motion_lists_the_motion_keys() {
    let device = Device::flex();
    let config = pointcloud_model(GeometryEngine::Kernels).with_motion(false);
    let err = load_authors_pointcloud_checkpoint(
        &fixture("authors_pointconv.pth"),
        &config,
        &head(),
        &device,
    )
    .unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("model_state_dict.mlp_geometry.0.weight (ours: mlp_geometry.fc1.weight)"),
        "{text}"
    );
    assert!(text.contains("model_state_dict.fine.3.bias"), "{text}");
}
