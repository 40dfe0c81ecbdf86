//! ConvNeXt (Liu et al. 2022) laid out like `torchvision.models.convnext`.
//!
//! Burn field names and torchvision's state-dict keys differ only by the path rewrites of
//! [`super::keys::torchvision_key_remap`]: `features.0` is [`ConvNeXt::stem`],
//! `features.{1,3,5,7}` are [`ConvNeXt::stages`], `features.{2,4,6}` are
//! [`ConvNeXt::downsamples`], `classifier.{0,2}` are [`ConvNeXt::norm`] and [`ConvNeXt::head`].

use super::stochastic_depth::StochasticDepth;
use burn::config::Config;
use burn::module::{Initializer, Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor};

/// LayerNorm epsilon torchvision's ConvNeXt uses everywhere.
const LAYER_NORM_EPS: f64 = 1e-6;

/// torchvision's ConvNeXt weight init: `trunc_normal_(std=0.02)` (its +-2 bounds are 100 std
/// away, so a plain normal), biases zero.
const WEIGHT_INIT: Initializer = Initializer::Normal {
    mean: 0.0,
    std: 0.02,
};

/// Configuration of a [`ConvNeXt`].
#[derive(Config, Debug)]
pub struct ConvNeXtConfig {
    /// Channels of the four stages (torchvision tiny: `[96, 192, 384, 768]`).
    pub dims: [usize; 4],
    /// Blocks per stage (torchvision tiny: `[3, 3, 9, 3]`).
    pub depths: [usize; 4],
    /// Width of the last Linear (1000 for torchvision's ImageNet classifier).
    pub num_outputs: usize,
    /// Stochastic-depth probability of the last block; it grows linearly from 0 over the blocks.
    #[config(default = 0.1)]
    pub stochastic_depth_prob: f64,
    /// Initial value of every block's layer scale.
    #[config(default = 1e-6)]
    pub layer_scale: f64,
}

/// A ConvNeXt image classifier / feature extractor.
#[derive(Module, Debug)]
pub struct ConvNeXt {
    /// Patchify stem: Conv2d 4x4 stride 4, then channels-first LayerNorm (`features.0`).
    pub stem: Stem,
    /// The four stages of ConvNeXt blocks (`features.1`, `.3`, `.5`, `.7`).
    pub stages: Vec<Vec<CnBlock>>,
    /// The three downsampling layers between stages (`features.2`, `.4`, `.6`).
    pub downsamples: Vec<Downsample>,
    /// LayerNorm on the pooled feature (`classifier.0`).
    pub norm: LayerNorm,
    /// The last Linear (`classifier.2`).
    pub head: Linear,
}

/// The patchify stem: a 4x4/4 convolution and a channels-first LayerNorm.
#[derive(Module, Debug)]
pub struct Stem {
    /// Conv2d(3 -> dims[0], 4x4, stride 4).
    pub conv: Conv2d,
    /// LayerNorm over channels.
    pub norm: LayerNorm,
}

/// A downsampling layer: a channels-first LayerNorm then a 2x2/2 convolution.
#[derive(Module, Debug)]
pub struct Downsample {
    /// LayerNorm over channels.
    pub norm: LayerNorm,
    /// Conv2d(C -> 2C, 2x2, stride 2).
    pub conv: Conv2d,
}

/// One ConvNeXt block (torchvision `CNBlock`): dwconv 7x7, LayerNorm, Linear 4x, GELU, Linear,
/// layer scale, stochastic depth, residual.
#[derive(Module, Debug)]
pub struct CnBlock {
    /// Depthwise Conv2d 7x7, padding 3 (`block.0`).
    pub dwconv: Conv2d,
    /// LayerNorm over channels, channels-last (`block.2`).
    pub norm: LayerNorm,
    /// Linear(C -> 4C) (`block.3`).
    pub pwconv1: Linear,
    /// Linear(4C -> C) (`block.5`).
    pub pwconv2: Linear,
    /// Per-channel scale of the branch, shape `[C, 1, 1]`.
    pub layer_scale: Param<Tensor<3>>,
    /// Drops the branch per sample while training.
    pub stochastic_depth: StochasticDepth,
}

/// A LayerNorm over the channels of an NCHW tensor (torchvision's `LayerNorm2d`).
pub fn layer_norm_2d(norm: &LayerNorm, x: Tensor<4>) -> Tensor<4> {
    normalize(norm, x.permute([0, 2, 3, 1])).permute([0, 3, 1, 2])
}

/// `norm` over the last dimension (torchvision's epsilon), through the training extension on flex.
fn normalize<const D: usize>(norm: &LayerNorm, x: Tensor<D>) -> Tensor<D> {
    crate::ops::layer_norm_forward(norm, LAYER_NORM_EPS, x)
}

fn layer_norm(channels: usize, device: &Device) -> LayerNorm {
    LayerNormConfig::new(channels)
        .with_epsilon(LAYER_NORM_EPS)
        .init(device)
}

fn conv(
    channels: [usize; 2],
    kernel: usize,
    stride: usize,
    groups: usize,
    device: &Device,
) -> Conv2d {
    let pad = (kernel - stride) / 2;
    let mut conv = Conv2dConfig::new(channels, [kernel, kernel])
        .with_stride([stride, stride])
        .with_groups(groups)
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .with_initializer(WEIGHT_INIT)
        .init(device);
    conv.bias = Some(Initializer::Zeros.init([channels[1]], device));
    conv
}

fn linear(d_input: usize, d_output: usize, device: &Device) -> Linear {
    let mut linear = LinearConfig::new(d_input, d_output)
        .with_initializer(WEIGHT_INIT)
        .init(device);
    linear.bias = Some(Initializer::Zeros.init([d_output], device));
    linear
}

impl ConvNeXtConfig {
    /// Multiply-accumulates of one `size` x `size` image as torchvision counts them (convolutions
    /// and Linears; norms and activations not counted): 4.456 G for tiny at 224 with its classifier.
    pub fn macs(&self, size: usize) -> f64 {
        let mut side = size / 4;
        // Stem: 4x4 stride-4 convolution from 3 channels.
        let mut macs = (side * side * self.dims[0] * 3 * 16) as f64;
        for (stage, (&c, depth)) in self.dims.iter().zip(self.depths).enumerate() {
            if stage > 0 {
                // Downsampling: 2x2 stride-2 convolution from the previous stage's channels.
                side /= 2;
                macs += (side * side * c * self.dims[stage - 1] * 4) as f64;
            }
            // Block: 7x7 depthwise, then Linear C -> 4C -> C on every pixel.
            macs += (depth * side * side * (c * 49 + 2 * c * 4 * c)) as f64;
        }
        macs + (self.dims[3] * self.num_outputs) as f64
    }

    /// Builds the network with torchvision's initialization.
    pub fn init(&self, device: &Device) -> ConvNeXt {
        let [d0, _, _, d3] = self.dims;
        let total_blocks: usize = self.depths.iter().sum();
        let mut block_id = 0;
        let stages = self
            .dims
            .iter()
            .zip(self.depths)
            .map(|(&dim, depth)| {
                (0..depth)
                    .map(|_| {
                        // torchvision: p * block_id / (total_blocks - 1.0), a 0/0 NaN for a single block.
                        let prob = if total_blocks > 1 {
                            self.stochastic_depth_prob * block_id as f64 / (total_blocks - 1) as f64
                        } else {
                            0.0
                        };
                        block_id += 1;
                        self.block(dim, prob, device)
                    })
                    .collect()
            })
            .collect();
        let downsamples = self
            .dims
            .windows(2)
            .map(|pair| Downsample {
                norm: layer_norm(pair[0], device),
                conv: conv([pair[0], pair[1]], 2, 2, 1, device),
            })
            .collect();
        ConvNeXt {
            stem: Stem {
                conv: conv([3, d0], 4, 4, 1, device),
                norm: layer_norm(d0, device),
            },
            stages,
            downsamples,
            norm: layer_norm(d3, device),
            head: linear(d3, self.num_outputs, device),
        }
    }

    fn block(&self, dim: usize, stochastic_depth_prob: f64, device: &Device) -> CnBlock {
        CnBlock {
            dwconv: conv([dim, dim], 7, 1, dim, device),
            norm: layer_norm(dim, device),
            pwconv1: linear(dim, 4 * dim, device),
            pwconv2: linear(4 * dim, dim, device),
            layer_scale: Initializer::Constant {
                value: self.layer_scale,
            }
            .init([dim, 1, 1], device),
            stochastic_depth: StochasticDepth::new(stochastic_depth_prob),
        }
    }
}

impl ConvNeXt {
    /// `[B, 3, H, W]` images to `[B, C_last]` pooled, normalized features (before the head).
    pub fn pooled(&self, images: Tensor<4>) -> Tensor<2> {
        let mut x = layer_norm_2d(&self.stem.norm, self.stem.conv.forward(images));
        for (i, stage) in self.stages.iter().enumerate() {
            if i > 0 {
                let down = &self.downsamples[i - 1];
                x = down.conv.forward(layer_norm_2d(&down.norm, x));
            }
            for block in stage {
                x = block.forward(x);
            }
        }
        let [b, c, h, w] = x.dims();
        let pooled = x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c]);
        normalize(&self.norm, pooled)
    }

    /// `[B, 3, H, W]` images to `[B, num_outputs]`.
    pub fn forward(&self, images: Tensor<4>) -> Tensor<2> {
        self.head.forward(self.pooled(images))
    }
}

impl CnBlock {
    /// `[B, C, H, W]` to `[B, C, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let branch = crate::ops::depthwise_forward(&self.dwconv, x.clone()).permute([0, 2, 3, 1]);
        let branch = crate::ops::channel_mlp_forward(
            &self.pwconv1,
            &self.pwconv2,
            self.layer_scale.val(),
            normalize(&self.norm, branch),
        );
        self.stochastic_depth.forward(branch.permute([0, 3, 1, 2])) + x
    }
}
