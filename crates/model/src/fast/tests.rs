//! The fast path against Burn's [`Egopat3dNet::step`] on small models whose BatchNorm statistics,
//! LayerNorm affines and layer scales are far from their initial values, so that the folding
//! and every block of the backbone are really exercised.

use burn::module::{Param, RunningState};
use burn::nn::{BatchNormConfig, LinearConfig};
use burn::tensor::Distribution;

use super::*;
use crate::backbone::{Backbone, BackboneName};
use crate::hand::LANDMARK_FEATURES;
use crate::head::{HeadConfig, Heads};
use crate::mlp::Mlp;
use crate::model::ModelConfig;
use crate::temporal::{Temporal, TemporalState, TransformerConfig};

const D: usize = 64;
const G: usize = 512;
const SIZE: usize = 32;
const FRAMES: usize = 3;

fn uniform(n: usize, low: f64, high: f64, device: &Device) -> Tensor<1> {
    Tensor::random([n], Distribution::Uniform(low, high), device)
}

/// Non-trivial BatchNorm affine and running statistics.
fn randomize_mlp(mlp: &mut Mlp, device: &Device) {
    let norm = &mut mlp.norm;
    let [n] = norm.gamma.val().dims();
    norm.gamma = Param::from_tensor(uniform(n, 0.5, 1.5, device));
    norm.beta = Param::from_tensor(uniform(n, -0.5, 0.5, device));
    norm.running_mean = RunningState::new(uniform(n, -0.3, 0.3, device));
    norm.running_var = RunningState::new(uniform(n, 0.2, 2.0, device));
}

/// Layer scales of order 1 (not torchvision's 1e-6) and non-trivial LayerNorm affines.
fn randomize_backbone(backbone: &mut Backbone, device: &Device) {
    let Backbone::ConvNeXt(net) = backbone else {
        return;
    };
    let mut norms = vec![&mut net.stem.norm, &mut net.norm];
    norms.extend(net.downsamples.iter_mut().map(|d| &mut d.norm));
    for block in net.stages.iter_mut().flatten() {
        let [c, _, _] = block.layer_scale.val().dims();
        block.layer_scale = Param::from_tensor(uniform(c, 0.5, 1.0, device).reshape([c, 1, 1]));
        norms.push(&mut block.norm);
    }
    for norm in norms {
        let [c] = norm.gamma.val().dims();
        norm.gamma = Param::from_tensor(uniform(c, 0.5, 1.5, device));
        norm.beta = Some(Param::from_tensor(uniform(c, -0.2, 0.2, device)));
    }
}

fn config(backbone: BackboneName, hand_input: bool, positional_encoding: bool) -> ModelConfig {
    ModelConfig::new()
        .with_backbone(backbone)
        .with_width(D)
        .with_hand_input(hand_input)
        .with_positional_encoding(positional_encoding)
        .with_heads(Heads::Target)
}

fn model(config: &ModelConfig, device: &Device) -> Egopat3dNet {
    let mut net = config
        .init(&HeadConfig::new().with_bins(G), device)
        .unwrap();
    randomize_backbone(&mut net.rgb_backbone, device);
    let mlps = [
        &mut net.initiala1,
        &mut net.initiala2,
        &mut net.contin1,
        &mut net.contin2,
        &mut net.x,
        &mut net.y,
        &mut net.z,
    ];
    for mlp in mlps
        .into_iter()
        .chain(net.hand.as_mut())
        .chain(net.fine.as_mut())
    {
        randomize_mlp(mlp, device);
    }
    net
}

/// max |a - b| / max |b|.
fn relative(a: &Tensor<2>, b: &Tensor<2>) -> f32 {
    let scale = b.clone().abs().max().into_scalar::<f32>().max(1e-12);
    (a.clone() - b.clone()).abs().max().into_scalar::<f32>() / scale
}

/// The largest relative difference of scores and LSTM states over `FRAMES` streamed frames.
fn stream_difference(net: &Egopat3dNet, fast: &FastNet, batch: usize, device: &Device) -> f32 {
    let (mut burn_state, mut fast_state) = (None, None);
    let mut worst = 0.0f32;
    for _ in 0..FRAMES {
        let image = Tensor::random(
            [batch, 3, SIZE, SIZE],
            Distribution::Normal(0.0, 1.0),
            device,
        );
        let landmarks = Tensor::random(
            [batch, LANDMARK_FEATURES],
            Distribution::Uniform(0.0, 1.0),
            device,
        );
        let (b_next, b_out) = net
            .step(
                burn_state.take(),
                image.clone(),
                landmarks.clone(),
                Heads::Target,
            )
            .unwrap();
        let (f_next, f_out) = fast.step(fast_state.take(), image, landmarks).unwrap();
        assert!(f_out.hand_x.is_none() && f_out.hand_y.is_none() && f_out.time.is_none());
        assert_eq!(f_out.x.dims(), [batch, G]);
        assert_eq!(f_next.frame, b_next.frame);
        for (f, b) in [
            (&f_out.x, &b_out.x),
            (&f_out.y, &b_out.y),
            (&f_out.z, &b_out.z),
        ] {
            worst = worst.max(relative(f, b));
        }
        let TemporalState::Lstm(bs) = &b_next.temporal else {
            panic!("LSTM models carry LSTM states");
        };
        assert_eq!(f_next.layers.len(), bs.len());
        for (f, b) in f_next.layers.iter().zip(bs) {
            let host = |v: &Vec<f32>| super::host_tensor(v.clone(), b.cell.dims(), device);
            worst = worst.max(relative(&host(&f.cell), &b.cell));
            worst = worst.max(relative(&host(&f.hidden), &b.hidden));
        }
        (burn_state, fast_state) = (Some(b_next), Some(f_next));
    }
    worst
}

fn assert_f32_parity(backbone: BackboneName, hand_input: bool, pe: bool, batch: usize) {
    let device = Device::flex();
    let net = model(&config(backbone, hand_input, pe), &device);
    let fast = FastNet::from_model(&net, Precision::F32).unwrap();
    assert_eq!(
        (fast.width(), fast.bins(), fast.hand_input()),
        (D, G, hand_input)
    );
    let diff = stream_difference(&net, &fast, batch, &device);
    println!("{backbone} hand={hand_input} pe={pe} B={batch}: largest relative difference {diff}");
    assert!(
        diff <= 1e-4,
        "{backbone} hand={hand_input} pe={pe} B={batch}: {diff}"
    );
}

#[test]
fn f32_matches_burn_with_hand_input_and_positional_encoding_batch_3() {
    assert_f32_parity(BackboneName::ConvnextMini, true, true, 3);
}

#[test]
fn f32_matches_burn_with_hand_input_batch_1() {
    assert_f32_parity(BackboneName::ConvnextMini, true, false, 1);
}

#[test]
fn f32_matches_burn_without_hand_input_with_positional_encoding_batch_1() {
    assert_f32_parity(BackboneName::ConvnextMini, false, true, 1);
}

#[test]
fn f32_matches_burn_without_hand_input_batch_3() {
    assert_f32_parity(BackboneName::ConvnextMini, false, false, 3);
}

#[test]
fn resnet_backbone_runs_on_burn_and_the_rest_matches() {
    assert_f32_parity(BackboneName::Resnet18, true, true, 2);
}

/// bf16 keeps 8 significant bits (relative rounding 2^-9 = 2e-3 per weight and activation);
/// with f32 accumulation the errors of the backbone, two MLPs, two LSTM layers and a head
/// partly cancel: about 2.5e-3 of the largest score is seen, 1e-2 is allowed.
#[test]
fn bf16_stays_close_to_burn() {
    let device = Device::flex();
    let net = model(&config(BackboneName::ConvnextMini, true, true), &device);
    let fast = FastNet::from_model(&net, Precision::Bf16).unwrap();
    assert_eq!(fast.precision(), Precision::Bf16);
    let diff = stream_difference(&net, &fast, 3, &device);
    println!("bf16: largest relative difference {diff}");
    assert!(diff <= 1e-2, "bf16: {diff}");
}

#[test]
fn convnext_tiny_matches_burn() {
    assert_f32_parity(BackboneName::ConvnextTiny, true, false, 1);
}

#[test]
fn the_network_can_be_shared_between_threads() {
    fn shared<T: Send + Sync>() {}
    shared::<FastNet>();
}

#[test]
fn a_transformer_model_is_unsupported() {
    let device = Device::flex();
    let net = config(BackboneName::ConvnextMini, true, true)
        .with_temporal(Temporal::Transformer)
        .with_transformer(TransformerConfig::new().with_n_heads(4).with_d_ff(32))
        .init(&HeadConfig::new().with_bins(G), &device)
        .unwrap();
    assert!(matches!(
        FastNet::from_model(&net, Precision::F32),
        Err(ModelError::Unsupported { .. })
    ));
}

#[test]
fn wrong_inputs_and_states_are_errors() {
    let device = Device::flex();
    let net = model(&config(BackboneName::ConvnextMini, true, false), &device);
    let fast = FastNet::from_model(&net, Precision::F32).unwrap();
    let image = || Tensor::<4>::zeros([2, 3, SIZE, SIZE], &device);
    let landmarks = |b| Tensor::<2>::zeros([b, LANDMARK_FEATURES], &device);
    let shape_error = |r: Result<(FastState, StepOutput), ModelError>| match r {
        Err(ModelError::Shape { what, .. }) => what,
        other => panic!("expected a shape error, got {other:?}"),
    };
    let bad = Tensor::<4>::zeros([2, 4, SIZE, SIZE], &device);
    assert_eq!(shape_error(fast.step(None, bad, landmarks(2))), "image");
    assert_eq!(
        shape_error(fast.step(None, image(), landmarks(3))),
        "landmarks"
    );
    let odd = Tensor::<4>::zeros([2, 3, 48, 48], &device);
    assert!(matches!(
        fast.step(None, odd, landmarks(2)),
        Err(ModelError::Input { what: "image", .. })
    ));
    // A state of batch 2 does not fit a step of batch 1.
    let (state, _) = fast.step(None, image(), landmarks(2)).unwrap();
    let one = Tensor::<4>::zeros([1, 3, SIZE, SIZE], &device);
    assert_eq!(
        shape_error(fast.step(Some(state), one, landmarks(1))),
        "LSTM state"
    );
}

#[test]
fn a_non_finite_weight_is_an_error_naming_it() {
    let device = Device::flex();
    let mut net = model(&config(BackboneName::ConvnextMini, false, false), &device);
    let [k, n] = net.z.fc2.weight.val().dims();
    let mut values = vec![0.1f32; k * n];
    values[7] = f32::NAN;
    net.z.fc2.weight =
        Param::from_tensor(Tensor::from_data(TensorData::new(values, [k, n]), &device));
    match FastNet::from_model(&net, Precision::F32) {
        Err(ModelError::FastWeights { what, .. }) => assert!(what.starts_with("z.fc2"), "{what}"),
        other => panic!("expected a weights error, got {other:?}"),
    }
}

/// Folding checked against numbers worked out by hand.
#[test]
fn batch_norm_folds_into_the_linear_before_it() {
    let device = Device::flex();
    let mut linear = LinearConfig::new(2, 2).init(&device);
    linear.weight = Param::from_tensor(Tensor::from_data([[1.0, 2.0], [3.0, 4.0]], &device));
    linear.bias = Some(Param::from_tensor(Tensor::from_data([0.5, -1.0], &device)));
    let mut norm = BatchNormConfig::new(2).with_epsilon(0.25).init(&device);
    norm.gamma = Param::from_tensor(Tensor::from_data([2.0, 3.0], &device));
    norm.beta = Param::from_tensor(Tensor::from_data([1.0, -1.0], &device));
    norm.running_mean = RunningState::new(Tensor::from_data([1.5, 1.0], &device));
    norm.running_var = RunningState::new(Tensor::from_data([3.75, 0.75], &device));
    let weights = extract::linear("fc1", linear).unwrap();
    let folded = extract::fold_batch_norm("mlp", weights, &norm).unwrap();
    // sqrt(var + eps) = [2, 1]: scales [1, 3]; b' = (b - mean) * s + beta = [0, -7].
    assert_eq!(folded.weight, vec![1.0, 6.0, 3.0, 12.0]);
    assert_eq!(folded.bias, Some(vec![0.0, -7.0]));
}
