//! `PointConvDensitySetAbstraction`: group each centroid's neighbours as `[xyz - centroid,
//! features]`, run the MLP, scale by `DensityNet(density)`, weight by `WeightNet(xyz - centroid)`
//! and sum over the neighbours (features [C, K] x weights [K, 16] -> 16 C, index `c * 16 + k`),
//! then Linear(16 C -> C), BatchNorm1d, ReLU.

use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

use super::conv_stack::{ConvStack, conv_bn_relu, conv_layers};
use super::geometry::LevelGeometry;

/// WeightNet's output channels (the reference's `WeightNet(3, 16)`).
pub const WEIGHTS: usize = 16;

/// WeightNet's hidden channels (3 -> 8 -> 8 -> 16).
const WEIGHT_HIDDEN: [usize; 2] = [8, 8];

/// DensityNet's hidden channels (1 -> 16 -> 8 -> 1).
const DENSITY_HIDDEN: [usize; 2] = [16, 8];

/// One level, in the reference's field names.
#[derive(Module, Debug)]
pub struct SetAbstraction {
    /// The MLP's 1x1 convolutions (`mlp_convs.{i}`), input `3 + C_in`.
    pub mlp_convs: Vec<Conv2d>,
    /// Their BatchNorm2d (`mlp_bns.{i}`).
    pub mlp_bns: Vec<BatchNorm>,
    /// Neighbour offset -> 16 weights.
    pub weightnet: ConvStack,
    /// Linear(16 C -> C).
    pub linear: Linear,
    /// BatchNorm1d(C) after it.
    pub bn_linear: BatchNorm,
    /// Scaled inverse density -> a factor per neighbour.
    pub densitynet: ConvStack,
}

impl SetAbstraction {
    /// A level on `in_channel` (= 3 + the input features) through `mlp`.
    pub fn new(in_channel: usize, mlp: &[usize], density_sigmoid: bool, device: &Device) -> Self {
        let channels: Vec<usize> = std::iter::once(in_channel)
            .chain(mlp.iter().copied())
            .collect();
        let (mlp_convs, mlp_bns) = conv_layers(&channels, device);
        let out = *channels.last().unwrap_or(&in_channel);
        let stack = |input: usize, hidden: [usize; 2], output: usize, sigmoid: bool| {
            ConvStack::new(&[input, hidden[0], hidden[1], output], sigmoid, device)
        };
        Self {
            mlp_convs,
            mlp_bns,
            weightnet: stack(3, WEIGHT_HIDDEN, WEIGHTS, false),
            linear: LinearConfig::new(WEIGHTS * out, out).init(device),
            bn_linear: BatchNormConfig::new(out).init(device),
            densitynet: stack(1, DENSITY_HIDDEN, 1, density_sigmoid),
        }
    }

    /// Features of the level's points [B, N, C_in] -> features of its centroids [B, S, C].
    pub fn forward(&self, features: Tensor<3>, geometry: &LevelGeometry) -> Tensor<3> {
        let [batch, s, k, _] = geometry.offsets.dims();
        let [_, n, c_in] = features.dims();
        let grouped = match &geometry.neighbours {
            Some(flat) => features
                .reshape([batch * n, c_in])
                .select(0, flat.clone())
                .reshape([batch, s, k, c_in]),
            None => features.unsqueeze_dim::<4>(1),
        };
        let grouped = Tensor::cat(vec![geometry.offsets.clone(), grouped], 3);
        // [B, S, K, C] -> torch's [B, C, K, S].
        let to_conv = |x: Tensor<4>| x.permute([0, 3, 2, 1]);
        let x = conv_bn_relu(&self.mlp_convs, &self.mlp_bns, to_conv(grouped), false);
        let x = x * self.densitynet.forward(to_conv(geometry.density.clone()));
        let weights = self.weightnet.forward(to_conv(geometry.offsets.clone()));
        // [B, S, C, K] x [B, S, K, 16] -> [B, S, C, 16] -> [B, S, 16 C].
        let x = x
            .permute([0, 3, 1, 2])
            .matmul(weights.permute([0, 3, 2, 1]));
        let [_, _, c, w] = x.dims();
        let x = self.linear.forward(x.reshape([batch, s, c * w]));
        relu(self.bn_linear.forward(x.swap_dims(1, 2))).swap_dims(1, 2)
    }
}
