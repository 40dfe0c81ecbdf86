//! The reference's stacks of 1x1 `Conv2d` + `BatchNorm2d` + activation over [B, C, K, S]
//! (`mlp_convs.{i}`, `mlp_bns.{i}`): the set abstraction's MLP, `WeightNet` and `DensityNet`.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};

/// A stack of 1x1 convolutions with BatchNorm, each followed by ReLU.
#[derive(Module, Debug)]
pub struct ConvStack {
    /// 1x1 convolutions, torch's `mlp_convs.{i}`.
    pub mlp_convs: Vec<Conv2d>,
    /// BatchNorm2d after each, torch's `mlp_bns.{i}`.
    pub mlp_bns: Vec<BatchNorm>,
    /// Whether the last layer ends in a sigmoid instead of ReLU (what `DensityNet` meant to do).
    pub last_sigmoid: bool,
}

/// `channels[0] -> channels[1] -> ...` convolutions and norms.
pub fn conv_layers(channels: &[usize], device: &Device) -> (Vec<Conv2d>, Vec<BatchNorm>) {
    channels
        .windows(2)
        .map(|w| {
            (
                Conv2dConfig::new([w[0], w[1]], [1, 1]).init(device),
                BatchNormConfig::new(w[1]).init(device),
            )
        })
        .unzip()
}

/// conv -> BN -> ReLU through every layer (`sigmoid` instead of ReLU after the last when asked).
pub fn conv_bn_relu(
    convs: &[Conv2d],
    norms: &[BatchNorm],
    mut x: Tensor<4>,
    last_sigmoid: bool,
) -> Tensor<4> {
    for (i, (conv, norm)) in convs.iter().zip(norms).enumerate() {
        x = norm.forward(conv.forward(x));
        x = if last_sigmoid && i + 1 == convs.len() {
            sigmoid(x)
        } else {
            relu(x)
        };
    }
    x
}

impl ConvStack {
    /// The stack through `channels` (input first).
    pub fn new(channels: &[usize], last_sigmoid: bool, device: &Device) -> Self {
        let (mlp_convs, mlp_bns) = conv_layers(channels, device);
        Self {
            mlp_convs,
            mlp_bns,
            last_sigmoid,
        }
    }

    /// [B, C_in, K, S] -> [B, C_out, K, S].
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        conv_bn_relu(&self.mlp_convs, &self.mlp_bns, x, self.last_sigmoid)
    }
}
