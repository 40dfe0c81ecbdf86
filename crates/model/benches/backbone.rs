//! Backbone inference speed on the default (flex) device: ms per frame for convnext_tiny and
//! resnet50 at batch 1, 224x224, and for convnext_mini on 25-frame clips; then where
//! convnext_tiny's first stage spends its time (depthwise 7x7 vs the pointwise MLP).
//!
//! Run: `cargo bench -p egopat3d-model --bench backbone`.

use burn::nn::conv::Conv2dConfig;
use burn::nn::{LayerNormConfig, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::gelu;
use burn::tensor::{Device, Distribution, Tensor};
use egopat3d_model::backbone::{BackboneConfig, BackboneName};

mod common;
use common::median_ms;

/// A timed operation.
type Op<'a> = Box<dyn Fn() + 'a>;

fn random(shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::random(shape, Distribution::Uniform(-1.0, 1.0), device)
}

fn backbone_ms_per_frame(
    name: BackboneName,
    shape: [usize; 4],
    iters: usize,
    device: &Device,
) -> f64 {
    let backbone = BackboneConfig::new(name, 1024, false).init(device);
    let images = random(shape, device);
    let ms = median_ms(2, iters, || {
        backbone.forward(images.clone()).into_data();
    });
    ms / shape[0] as f64
}

fn main() {
    let device = Device::flex();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("device flex, {threads} hardware threads, median of timed runs after 2 warm-up runs");
    for (name, shape, iters) in [
        (BackboneName::ConvnextTiny, [1, 3, 224, 224], 7),
        (BackboneName::Resnet50, [1, 3, 224, 224], 7),
        (BackboneName::ConvnextMini, [1, 3, 224, 224], 9),
        (BackboneName::ConvnextMini, [25, 3, 112, 112], 5),
        (BackboneName::ConvnextMini, [25, 3, 64, 64], 7),
    ] {
        let ms = backbone_ms_per_frame(name, shape, iters, &device);
        println!("{name:<14} input {shape:?}: {ms:8.2} ms/frame");
    }

    // convnext_tiny stage 1 (3 blocks at 96 x 56 x 56): which part of a block costs what.
    let dwconv = Conv2dConfig::new([96, 96], [7, 7])
        .with_groups(96)
        .with_padding(PaddingConfig2d::Explicit(3, 3, 3, 3))
        .init(&device);
    let dense = Conv2dConfig::new([96, 96], [7, 7])
        .with_padding(PaddingConfig2d::Explicit(3, 3, 3, 3))
        .init(&device);
    let norm = LayerNormConfig::new(96).with_epsilon(1e-6).init(&device);
    let pw1 = LinearConfig::new(96, 384).init(&device);
    let pw2 = LinearConfig::new(384, 96).init(&device);
    let x = random([1, 96, 56, 56], &device);
    let x_last = x.clone().permute([0, 2, 3, 1]);
    let hidden = pw1.forward(x_last.clone());
    let ops: [(&str, Op); 6] = [
        (
            "depthwise conv 7x7 (96 groups)",
            Box::new(|| drop(dwconv.forward(x.clone()).into_data())),
        ),
        (
            "dense conv 7x7 96->96 (49x more MACs)",
            Box::new(|| drop(dense.forward(x.clone()).into_data())),
        ),
        (
            "permute + LayerNorm (channels-last)",
            Box::new(|| drop(norm.forward(x.clone().permute([0, 2, 3, 1])).into_data())),
        ),
        (
            "Linear 96->384, GELU, Linear 384->96",
            Box::new(|| drop(pw2.forward(gelu(pw1.forward(x_last.clone()))).into_data())),
        ),
        (
            "  Linear 96->384 alone",
            Box::new(|| drop(pw1.forward(x_last.clone()).into_data())),
        ),
        (
            "  GELU (erf) alone on [1, 56, 56, 384]",
            Box::new(|| drop(gelu(hidden.clone()).into_data())),
        ),
    ];
    println!("convnext_tiny stage-1 block parts at [1, 96, 56, 56]:");
    for (label, op) in ops {
        println!("  {label:<40} {:8.2} ms", median_ms(2, 9, op));
    }
}
