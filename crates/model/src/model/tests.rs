//! The network at CPU scale: streaming equals the clip forward, the initial-state wiring, heads,
//! BatchNorm modes and the paper's parameter counts.

use burn::module::Module;
use burn::tensor::Distribution;

use super::*;

const G: usize = 8;
const D: usize = 16;
const SIZE: usize = 32;

fn small(temporal: Temporal) -> ModelConfig {
    ModelConfig::new()
        .with_backbone(BackboneName::ConvnextMini)
        .with_width(D)
        .with_temporal(temporal)
        .with_positional_encoding(true)
        .with_transformer(TransformerConfig::new().with_n_heads(4).with_d_ff(32))
}

fn head() -> HeadConfig {
    HeadConfig::new().with_bins(G)
}

fn inputs(batch: usize, frames: usize, device: &Device) -> (Tensor<5>, Tensor<3>) {
    let images = Tensor::random(
        [batch, frames, 3, SIZE, SIZE],
        Distribution::Normal(0.0, 1.0),
        device,
    );
    let landmarks = Tensor::random(
        [batch, frames, LANDMARK_FEATURES],
        Distribution::Uniform(0.0, 1.0),
        device,
    );
    (images, landmarks)
}

fn max_diff<const R: usize>(a: Tensor<R>, b: Tensor<R>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

fn streamed(net: &Egopat3dNet, images: &Tensor<5>, landmarks: &Tensor<3>) -> Vec<StepOutput> {
    let [_, frames, _, _, _] = images.dims();
    let mut state = None;
    (0..frames)
        .map(|t| {
            let image = images.clone().narrow(1, t, 1).squeeze_dim(1);
            let lm = landmarks.clone().narrow(1, t, 1).squeeze_dim(1);
            let (next, out) = net
                .step(state.take(), image, lm, Heads::TargetHandTime)
                .unwrap();
            state = Some(next);
            out
        })
        .collect()
}

fn assert_stream_equals_clip(temporal: Temporal) {
    let device = Device::flex();
    let net = small(temporal).init(&head(), &device).unwrap();
    let (images, landmarks) = inputs(2, 5, &device);
    let clip = net
        .forward_clip(images.clone(), landmarks.clone(), Heads::TargetHandTime)
        .unwrap();
    let steps = streamed(&net, &images, &landmarks);
    let frame = |scores: &Tensor<3>, t: usize| scores.clone().narrow(1, t, 1).squeeze_dim::<2>(1);
    for (t, step) in steps.iter().enumerate() {
        let pairs = [
            (&clip.x, &step.x),
            (&clip.y, &step.y),
            (&clip.z, &step.z),
            (clip.hand_x.as_ref().unwrap(), step.hand_x.as_ref().unwrap()),
            (clip.hand_y.as_ref().unwrap(), step.hand_y.as_ref().unwrap()),
            (clip.time.as_ref().unwrap(), step.time.as_ref().unwrap()),
        ];
        for (whole, one) in pairs {
            let diff = max_diff(frame(whole, t), one.clone());
            assert!(diff < 1e-5, "{temporal:?} frame {t}: {diff}");
        }
    }
}

#[test]
fn lstm_streaming_equals_the_clip_forward() {
    assert_stream_equals_clip(Temporal::Lstm);
}

#[test]
fn transformer_streaming_equals_the_clip_forward() {
    assert_stream_equals_clip(Temporal::Transformer);
}

#[test]
fn first_lstm_state_comes_from_the_initial_mlps_of_u1() {
    let device = Device::flex();
    let net = small(Temporal::Lstm)
        .with_positional_encoding(false)
        .init(&head(), &device)
        .unwrap();
    let (images, landmarks) = inputs(2, 1, &device);
    let clip = net
        .forward_clip(images.clone(), landmarks.clone(), Heads::Target)
        .unwrap();

    // u_1 by hand from the parts: fine(v ++ hand(LM)).
    let v = net.rgb_backbone.forward(images.squeeze_dim(1));
    let h = net.hand.as_ref().unwrap().forward(landmarks.squeeze_dim(1));
    let u = net
        .fine
        .as_ref()
        .unwrap()
        .forward(Tensor::cat(vec![v, h], 1));
    let TemporalNet::Lstm(lstm) = &net.temporalnet else {
        unreachable!()
    };
    let run = |cell: [&Mlp; 2], hidden: [&Mlp; 2]| {
        let mut x = u.clone().unsqueeze_dim::<3>(1);
        for k in 0..2 {
            let state = LstmState::new(cell[k].forward(u.clone()), hidden[k].forward(u.clone()));
            x = lstm.layers[k].forward(x, Some(state)).0;
        }
        net.x.forward(x.squeeze_dim(1))
    };
    let first = clip.x.squeeze_dim::<2>(1);
    let wired = run(
        [&net.initiala1, &net.initiala2],
        [&net.contin1, &net.contin2],
    );
    assert!(max_diff(first.clone(), wired) < 1e-5);
    // The test can tell: cell and hidden swapped gives another output.
    let swapped = run(
        [&net.contin1, &net.contin2],
        [&net.initiala1, &net.initiala2],
    );
    assert!(max_diff(first, swapped) > 1e-4);
}

#[test]
fn inference_can_skip_the_auxiliary_heads_and_ablations_drop_modules() {
    let device = Device::flex();
    let net = small(Temporal::Lstm).init(&head(), &device).unwrap();
    let (images, landmarks) = inputs(1, 2, &device);
    let out = net
        .forward_clip(images.clone(), landmarks.clone(), Heads::Target)
        .unwrap();
    assert!(out.hand_x.is_none() && out.hand_y.is_none() && out.time.is_none());
    assert_eq!(out.x.dims(), [1, 2, G]);

    let ablated = small(Temporal::Lstm)
        .with_hand_input(false)
        .with_heads(Heads::Target)
        .init(&head(), &device)
        .unwrap();
    assert!(
        ablated.hand.is_none()
            && ablated.fine.is_none()
            && ablated.handx.is_none()
            && ablated.time.is_none()
    );
    let out = ablated
        .forward_clip(images, landmarks, Heads::TargetHandTime)
        .unwrap();
    assert!(out.time.is_none());
}

#[test]
fn wrong_shapes_and_configs_are_errors() {
    let device = Device::flex();
    let net = small(Temporal::Lstm).init(&head(), &device).unwrap();
    let (images, _) = inputs(1, 2, &device);
    let landmarks = Tensor::zeros([1, 2, 40], &device);
    assert!(matches!(
        net.forward_clip(images, landmarks, Heads::TargetHandTime),
        Err(ModelError::Shape {
            what: "landmarks",
            ..
        })
    ));
    assert!(
        small(Temporal::Lstm)
            .with_width(15)
            .init(&head(), &device)
            .is_err()
    );
    assert!(
        small(Temporal::Transformer)
            .with_positional_encoding(false)
            .with_width(18)
            .init(&head(), &device)
            .is_err()
    );
}

#[test]
fn training_mode_uses_per_frame_batch_statistics_and_gradients_reach_every_part() {
    let device = Device::flex().autodiff();
    let net = small(Temporal::Lstm).init(&head(), &device).unwrap();
    let (images, landmarks) = inputs(3, 2, &device);
    let out = net
        .forward_clip(images.clone(), landmarks.clone(), Heads::TargetHandTime)
        .unwrap();
    // Frame 0's hand heads see only frame 0 (v_0 and its own BatchNorm batch).
    let (images2, _) = inputs(3, 2, &device);
    let images2 = Tensor::cat(vec![images.narrow(1, 0, 1), images2.narrow(1, 1, 1)], 1);
    let out2 = net
        .forward_clip(images2, landmarks, Heads::TargetHandTime)
        .unwrap();
    let first = |t: &Option<Tensor<3>>| t.clone().unwrap().narrow(1, 0, 1);
    assert!(max_diff(first(&out.hand_x), first(&out2.hand_x)) < 1e-6);
    // ... which folding frames into one BatchNorm batch would break.
    assert!(
        max_diff(
            out.hand_x.clone().unwrap().narrow(1, 1, 1),
            out2.hand_x.unwrap().narrow(1, 1, 1)
        ) > 1e-4
    );

    let loss = (out.x.sum() + out.hand_x.unwrap().sum() + out.time.unwrap().sum()).backward();
    let backbone_head = match &net.rgb_backbone {
        Backbone::ConvNeXt(n) => n.head.weight.val(),
        Backbone::ResNet(n) => n.fc.weight.val(),
    };
    for (name, weight) in [
        ("rgb_backbone", backbone_head),
        ("hand", net.hand.as_ref().unwrap().fc1.weight.val()),
        ("initiala1", net.initiala1.fc1.weight.val()),
        ("contin2", net.contin2.fc2.weight.val()),
    ] {
        let grad = weight
            .grad(&loss)
            .unwrap_or_else(|| panic!("no gradient for {name}"));
        assert!(
            grad.abs().sum().into_scalar::<f32>() > 0.0,
            "zero gradient for {name}"
        );
    }
    // The running statistics moved (momentum 0.1 from mean 0).
    let mean = net.x.norm.running_mean.value_sync();
    assert!(mean.abs().sum().into_scalar::<f32>() > 0.0);
}

/// The whole-model counts of METHOD.md (the authors' `Baseline_RGB`, D = 1024, G = 5120).
#[test]
fn parameter_counts_match_the_reference_module() {
    let device = Device::flex();
    let rows = [
        (
            BackboneName::ConvnextTiny,
            true,
            Heads::TargetHandTime,
            260_614_240,
        ),
        (
            BackboneName::ConvnextTiny,
            false,
            Heads::TargetHandTime,
            255_274_080,
        ),
        (BackboneName::ConvnextTiny, true, Heads::Target, 166_180_960),
        (
            BackboneName::ConvnextTiny,
            false,
            Heads::Target,
            160_840_800,
        ),
        (
            BackboneName::Resnet50,
            true,
            Heads::TargetHandTime,
            257_612_864,
        ),
        (BackboneName::Resnet50, false, Heads::Target, 157_839_424),
        (
            BackboneName::Resnet101,
            true,
            Heads::TargetHandTime,
            276_604_992,
        ),
        // Single-loss rows (Post+Hand+LHand, Post+Hand+LTime): the 3-head count plus one head
        // Linear(D, 5D) + BN(5D) + Linear(5D, G) = 31,477,760 (= (260,614,240 - 166,180,960) / 3)
        // per extra head.
        (
            BackboneName::ConvnextTiny,
            true,
            Heads::TargetHand,
            166_180_960 + 2 * 31_477_760,
        ),
        (
            BackboneName::ConvnextTiny,
            true,
            Heads::TargetTime,
            166_180_960 + 31_477_760,
        ),
    ];
    for (backbone, hand_input, heads, want) in rows {
        let config = ModelConfig::new()
            .with_backbone(backbone)
            .with_hand_input(hand_input)
            .with_heads(heads);
        let net = config.init(&HeadConfig::new(), &device).unwrap();
        // Burn's num_params also counts BatchNorm running statistics (torch buffers); ConvNeXt has
        // none of its own, so the difference is exactly the network's BatchNorm1d buffers.
        if backbone == BackboneName::ConvnextTiny {
            assert_eq!(
                net.num_params() - net.parameter_count(),
                2 * batch_norm_features(&config)
            );
        }
        assert_eq!(
            net.parameter_count(),
            want,
            "{backbone} hand={hand_input} {heads:?}"
        );
    }
}

/// Features of every BatchNorm1d outside the backbone (their running mean and var are buffers).
fn batch_norm_features(config: &ModelConfig) -> usize {
    let d = config.width;
    let hand = if config.hand_input { 2 * d + d } else { 0 };
    let heads = config.heads.count();
    hand + 2 * 2 * d + 2 * 3 * d + heads * 5 * d
}
