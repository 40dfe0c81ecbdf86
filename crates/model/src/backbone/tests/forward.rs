//! Forward passes: output shapes, and whole networks against the plain-loop reference.

use super::naive::{self, Img, batch_norm, conv2d, gelu, layer_norm, linear, max_pool, values};
use crate::backbone::convnext::ConvNeXt;
use crate::backbone::resnet::{ResNet, ResidualBlock};
use crate::backbone::{Backbone, BackboneConfig, BackboneName};
use burn::module::Module;
use burn::nn::{BatchNorm, LayerNorm, Linear};
use burn::tensor::{Device, Distribution, Tensor};

fn images(shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::random(shape, Distribution::Uniform(-1.0, 1.0), device)
}

fn img(t: &Tensor<4>) -> Img {
    let [_, c, h, w] = t.dims();
    Img {
        c,
        h,
        w,
        v: values(t.clone()),
    }
}

fn ln(x: &[f64], norm: &LayerNorm) -> Vec<f64> {
    let beta = norm
        .beta
        .as_ref()
        .map(|b| values(b.val()))
        .unwrap_or_default();
    layer_norm(x, &values(norm.gamma.val()), &beta, 1e-6)
}

fn ln2d(x: &Img, norm: &LayerNorm) -> Img {
    x.map_pixels(|p| ln(&p, norm))
}

fn bn(x: &Img, norm: &BatchNorm) -> Img {
    batch_norm(
        x,
        &values(norm.gamma.val()),
        &values(norm.beta.val()),
        &values(norm.running_mean.value()),
        &values(norm.running_var.value()),
        1e-5,
    )
}

fn fc(x: &[f64], layer: &Linear) -> Vec<f64> {
    let bias = layer
        .bias
        .as_ref()
        .map(|b| values(b.val()))
        .unwrap_or_default();
    linear(x, &values(layer.weight.val()), &bias)
}

/// torchvision's ConvNeXt.forward, written out with loops.
fn naive_convnext(net: &ConvNeXt, x: &Img) -> Vec<f64> {
    let stem = conv2d(
        x,
        &net.stem.conv.weight,
        net.stem.conv.bias.as_ref(),
        4,
        0,
        1,
    );
    let mut x = ln2d(&stem, &net.stem.norm);
    for (i, stage) in net.stages.iter().enumerate() {
        if i > 0 {
            let down = &net.downsamples[i - 1];
            x = conv2d(
                &ln2d(&x, &down.norm),
                &down.conv.weight,
                down.conv.bias.as_ref(),
                2,
                0,
                1,
            );
        }
        for block in stage {
            let y = conv2d(
                &x,
                &block.dwconv.weight,
                block.dwconv.bias.as_ref(),
                1,
                3,
                x.c,
            );
            let scale = values(block.layer_scale.val());
            let y = y.map_pixels(|p| {
                let hidden: Vec<f64> = fc(&ln(&p, &block.norm), &block.pwconv1)
                    .into_iter()
                    .map(gelu)
                    .collect();
                let out = fc(&hidden, &block.pwconv2);
                out.iter().zip(&scale).map(|(a, s)| a * s).collect()
            });
            x = x.add(&y);
        }
    }
    fc(&ln(&x.mean_pool(), &net.norm), &net.head)
}

/// torchvision's ResNet.forward, written out with loops.
fn naive_resnet(net: &ResNet, x: &Img) -> Vec<f64> {
    let x = bn(&conv2d(x, &net.conv1.weight, None, 2, 3, 1), &net.bn1).relu();
    let mut x = max_pool(&x, 3, 2, 1);
    for block in [&net.layer1, &net.layer2, &net.layer3, &net.layer4]
        .into_iter()
        .flatten()
    {
        let (branch, downsample) = match block {
            ResidualBlock::Basic(b) => {
                let stride = b.conv1.stride[0];
                let y = bn(&conv2d(&x, &b.conv1.weight, None, stride, 1, 1), &b.bn1).relu();
                (
                    bn(&conv2d(&y, &b.conv2.weight, None, 1, 1, 1), &b.bn2),
                    &b.downsample,
                )
            }
            ResidualBlock::Bottleneck(b) => {
                let stride = b.conv2.stride[0];
                let y = bn(&conv2d(&x, &b.conv1.weight, None, 1, 0, 1), &b.bn1).relu();
                let y = bn(&conv2d(&y, &b.conv2.weight, None, stride, 1, 1), &b.bn2).relu();
                (
                    bn(&conv2d(&y, &b.conv3.weight, None, 1, 0, 1), &b.bn3),
                    &b.downsample,
                )
            }
        };
        let shortcut = match downsample {
            Some(d) => bn(
                &conv2d(&x, &d.conv.weight, None, d.conv.stride[0], 0, 1),
                &d.bn,
            ),
            None => x.clone(),
        };
        x = branch.add(&shortcut).relu();
    }
    fc(&x.mean_pool(), &net.fc)
}

fn assert_close(ours: Tensor<2>, reference: &[f64]) {
    let ours = values(ours);
    assert_eq!(ours.len(), reference.len());
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let max_diff = ours
        .iter()
        .zip(reference)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        // f32 vs f64 round-off is ~1e-6 relative here; tanh-GELU instead of erf-GELU is ~1e-5.
        max_diff <= 5e-6 * scale.max(1.0),
        "max |ours - reference| = {max_diff:e} at output scale {scale:e}"
    );
}

fn random_backbone(name: BackboneName, out_dim: usize, device: &Device) -> Backbone {
    naive::randomize_small_params(BackboneConfig::new(name, out_dim, false).init(device))
}

#[test]
fn convnext_mini_matches_the_loop_reference() {
    let device = Device::flex();
    let Backbone::ConvNeXt(net) = random_backbone(BackboneName::ConvnextMini, 10, &device) else {
        panic!("convnext_mini is a ConvNeXt");
    };
    let x = images([1, 3, 64, 64], &device);
    assert_close(net.forward(x.clone()), &naive_convnext(&net, &img(&x)));
}

#[test]
fn resnet18_and_resnet50_match_the_loop_reference() {
    let device = Device::flex();
    for name in [BackboneName::Resnet18, BackboneName::Resnet50] {
        let Backbone::ResNet(net) = random_backbone(name, 10, &device) else {
            panic!("{name} is a ResNet");
        };
        let x = images([1, 3, 32, 32], &device);
        assert_close(net.forward(x.clone()), &naive_resnet(&net, &img(&x)));
    }
}

#[test]
fn output_shapes() {
    let device = Device::flex();
    let cases = [
        (BackboneName::ConvnextMini, [2, 3, 64, 64], 32),
        (BackboneName::ConvnextMini, [3, 3, 112, 96], 8),
        (BackboneName::ConvnextTiny, [1, 3, 32, 32], 16),
        (BackboneName::Resnet18, [2, 3, 40, 40], 16),
        (BackboneName::Resnet50, [1, 3, 32, 32], 16),
        (BackboneName::ResnetMini, [2, 3, 64, 64], 64),
    ];
    for (name, shape, out_dim) in cases {
        let backbone = BackboneConfig::new(name, out_dim, false).init(&device);
        let out = backbone.forward(images(shape, &device));
        assert_eq!(out.dims(), [shape[0], out_dim], "{name} on {shape:?}");
        let out: Vec<f32> = out.into_data().try_to_vec().unwrap();
        assert!(
            out.iter().all(|v| v.is_finite()),
            "{name}: non-finite output"
        );
    }
}

#[test]
fn classifier_gives_1000_outputs_and_counts_stay_after_materializing() {
    let device = Device::flex();
    for name in [BackboneName::ConvnextMini, BackboneName::Resnet18] {
        let backbone = BackboneConfig::new(name, 5, true).init(&device);
        let lazy = (backbone.num_params(), backbone.parameter_count());
        assert_eq!(backbone.feature_dim(), 1000);
        let out = backbone.forward(images([1, 3, 32, 32], &device));
        assert_eq!(out.dims(), [1, 1000]);
        let materialized = (backbone.num_params(), backbone.parameter_count());
        assert_eq!(materialized, lazy, "{name}");
    }
}

#[test]
fn stochastic_depth_grows_linearly_like_torchvision() {
    let device = Device::flex();
    let Backbone::ConvNeXt(net) =
        BackboneConfig::new(BackboneName::ConvnextTiny, 8, false).init(&device)
    else {
        panic!("convnext_tiny is a ConvNeXt");
    };
    let probs: Vec<f64> = net
        .stages
        .iter()
        .flatten()
        .map(|b| b.stochastic_depth.prob)
        .collect();
    assert_eq!(probs.len(), 18);
    for (i, p) in probs.iter().enumerate() {
        assert!((p - 0.1 * i as f64 / 17.0).abs() < 1e-12, "block {i}: {p}");
    }
    let layer_scale: Vec<f64> = values(net.stages[1][2].layer_scale.val());
    assert!(layer_scale.iter().all(|v| (*v - 1e-6).abs() < 1e-12));
    let custom = BackboneConfig::new(BackboneName::ConvnextTiny, 8, false)
        .with_stochastic_depth_prob(Some(0.0))
        .init(&device);
    let Backbone::ConvNeXt(custom) = custom else {
        panic!("convnext_tiny is a ConvNeXt");
    };
    assert!(
        custom
            .stages
            .iter()
            .flatten()
            .all(|b| b.stochastic_depth.prob == 0.0)
    );
}

#[test]
fn eval_forward_is_deterministic_and_train_mode_drops_paths() {
    // On an autodiff device stochastic depth is active; a frozen (valid) copy is not.
    let device = Device::flex();
    let config = BackboneConfig::new(BackboneName::ConvnextMini, 4, false)
        .with_stochastic_depth_prob(Some(0.9));
    let backbone = naive::randomize_small_params(config.init(&device));
    let x = images([4, 3, 32, 32], &device);
    let a = values(backbone.forward(x.clone()));
    let b = values(backbone.forward(x.clone()));
    assert_eq!(a, b);
    let autodiff = device.clone().autodiff();
    let train = backbone.fork(&autodiff);
    let x_train = Tensor::<4>::from_data(x.to_data(), &autodiff);
    let runs: Vec<Vec<f64>> = (0..4)
        .map(|_| values(train.forward(x_train.clone())))
        .collect();
    assert!(
        runs.iter().any(|r| r != &a),
        "stochastic depth never dropped a path"
    );
}
