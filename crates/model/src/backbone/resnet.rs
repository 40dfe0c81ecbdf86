//! ResNet (He et al. 2016) laid out like `torchvision.models.resnet` (v1.5: the stride of a
//! Bottleneck sits on its 3x3 convolution).
//!
//! Burn field names equal torchvision's state-dict keys except `downsample.{0,1}`, which are
//! [`Downsample::conv`] and [`Downsample::bn`] here (see [`super::keys::torchvision_key_remap`]).

use burn::config::Config;
use burn::module::{Initializer, Module};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Which residual block a ResNet stacks.
#[derive(Config, Debug, Copy, PartialEq, Eq)]
pub enum BlockKind {
    /// Two 3x3 convolutions (ResNet-18/34), expansion 1.
    Basic,
    /// 1x1, 3x3, 1x1 convolutions (ResNet-50/101/152), expansion 4.
    Bottleneck,
}

impl BlockKind {
    /// Output channels of a block over its `planes`.
    pub fn expansion(self) -> usize {
        match self {
            BlockKind::Basic => 1,
            BlockKind::Bottleneck => 4,
        }
    }
}

/// Configuration of a [`ResNet`].
#[derive(Config, Debug)]
pub struct ResNetConfig {
    /// The residual block kind.
    pub block: BlockKind,
    /// Blocks in `layer1..layer4` (ResNet-50: `[3, 4, 6, 3]`).
    pub layers: [usize; 4],
    /// Width of the last Linear `fc` (1000 for torchvision's ImageNet classifier).
    pub num_outputs: usize,
    /// Planes of the stem and `layer1` (torchvision: 64); each later layer doubles them.
    #[config(default = 64)]
    pub width: usize,
}

/// A ResNet image classifier / feature extractor.
#[derive(Module, Debug)]
pub struct ResNet {
    /// Conv2d(3 -> w, 7x7, stride 2, padding 3, no bias); w = 64 in torchvision.
    pub conv1: Conv2d,
    /// BatchNorm2d(w).
    pub bn1: BatchNorm,
    /// MaxPool2d(3x3, stride 2, padding 1).
    pub maxpool: MaxPool2d,
    /// w planes, stride 1.
    pub layer1: Vec<ResidualBlock>,
    /// 2w planes, stride 2.
    pub layer2: Vec<ResidualBlock>,
    /// 4w planes, stride 2.
    pub layer3: Vec<ResidualBlock>,
    /// 8w planes, stride 2.
    pub layer4: Vec<ResidualBlock>,
    /// The last Linear.
    pub fc: Linear,
}

/// One residual block; the variant name does not appear in torchvision-style keys.
// Built once per network and never moved in a hot loop, so the variants' size gap is harmless
// (and the Module derive does not see through a Box).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum ResidualBlock {
    /// torchvision `BasicBlock`.
    Basic(BasicBlock),
    /// torchvision `Bottleneck`.
    Bottleneck(Bottleneck),
}

/// torchvision `BasicBlock`: conv3x3(stride), BN, ReLU, conv3x3, BN, + shortcut, ReLU.
#[derive(Module, Debug)]
pub struct BasicBlock {
    /// 3x3, carries the stride.
    pub conv1: Conv2d,
    /// BatchNorm2d.
    pub bn1: BatchNorm,
    /// 3x3.
    pub conv2: Conv2d,
    /// BatchNorm2d.
    pub bn2: BatchNorm,
    /// Projection shortcut where the shape changes.
    pub downsample: Option<Downsample>,
}

/// torchvision `Bottleneck`: conv1x1, conv3x3(stride), conv1x1 (x4), each with BN.
#[derive(Module, Debug)]
pub struct Bottleneck {
    /// 1x1 reduce.
    pub conv1: Conv2d,
    /// BatchNorm2d.
    pub bn1: BatchNorm,
    /// 3x3, carries the stride.
    pub conv2: Conv2d,
    /// BatchNorm2d.
    pub bn2: BatchNorm,
    /// 1x1 expand (x4).
    pub conv3: Conv2d,
    /// BatchNorm2d.
    pub bn3: BatchNorm,
    /// Projection shortcut where the shape changes.
    pub downsample: Option<Downsample>,
}

/// Projection shortcut: conv1x1(stride, no bias) and BN (torchvision `downsample.{0,1}`).
#[derive(Module, Debug)]
pub struct Downsample {
    /// 1x1 convolution with the block's stride.
    pub conv: Conv2d,
    /// BatchNorm2d.
    pub bn: BatchNorm,
}

/// torchvision's conv init: `kaiming_normal_(mode="fan_out", nonlinearity="relu")`.
const CONV_INIT: Initializer = Initializer::KaimingNormal {
    gain: std::f64::consts::SQRT_2,
    fan_out_only: true,
};

fn conv(channels: [usize; 2], kernel: usize, stride: usize, device: &Device) -> Conv2d {
    let pad = kernel / 2;
    Conv2dConfig::new(channels, [kernel, kernel])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .with_bias(false)
        .with_initializer(CONV_INIT)
        .init(device)
}

/// BatchNorm2d with torchvision's eps 1e-5 and momentum 0.1.
fn bn(channels: usize, device: &Device) -> BatchNorm {
    BatchNormConfig::new(channels)
        .with_epsilon(1e-5)
        .with_momentum(0.1)
        .init(device)
}

impl ResNetConfig {
    /// Builds the network with torchvision's initialization.
    pub fn init(&self, device: &Device) -> ResNet {
        let w = self.width;
        let mut in_planes = w;
        let mut layer = |planes: usize, blocks: usize, stride: usize| -> Vec<ResidualBlock> {
            (0..blocks)
                .map(|j| {
                    let stride = if j == 0 { stride } else { 1 };
                    let block = self.block(in_planes, planes, stride, device);
                    in_planes = planes * self.block.expansion();
                    block
                })
                .collect()
        };
        let [l1, l2, l3, l4] = self.layers;
        let (layer1, layer2, layer3, layer4) = (
            layer(w, l1, 1),
            layer(2 * w, l2, 2),
            layer(4 * w, l3, 2),
            layer(8 * w, l4, 2),
        );
        ResNet {
            conv1: conv([3, w], 7, 2, device),
            bn1: bn(w, device),
            maxpool: MaxPool2dConfig::new([3, 3])
                .with_strides([2, 2])
                .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                .init(),
            layer1,
            layer2,
            layer3,
            layer4,
            fc: LinearConfig::new(self.pooled_dim(), self.num_outputs).init(device),
        }
    }

    /// Width of the pooled feature the `fc` reads (8w x expansion: 512 x expansion in torchvision).
    pub fn pooled_dim(&self) -> usize {
        8 * self.width * self.block.expansion()
    }

    fn block(
        &self,
        in_planes: usize,
        planes: usize,
        stride: usize,
        device: &Device,
    ) -> ResidualBlock {
        let out_planes = planes * self.block.expansion();
        let downsample = (stride != 1 || in_planes != out_planes).then(|| Downsample {
            conv: conv([in_planes, out_planes], 1, stride, device),
            bn: bn(out_planes, device),
        });
        match self.block {
            BlockKind::Basic => ResidualBlock::Basic(BasicBlock {
                conv1: conv([in_planes, planes], 3, stride, device),
                bn1: bn(planes, device),
                conv2: conv([planes, planes], 3, 1, device),
                bn2: bn(planes, device),
                downsample,
            }),
            BlockKind::Bottleneck => ResidualBlock::Bottleneck(Bottleneck {
                conv1: conv([in_planes, planes], 1, 1, device),
                bn1: bn(planes, device),
                conv2: conv([planes, planes], 3, stride, device),
                bn2: bn(planes, device),
                conv3: conv([planes, out_planes], 1, 1, device),
                bn3: bn(out_planes, device),
                downsample,
            }),
        }
    }
}

impl ResNet {
    /// `[B, 3, H, W]` images to `[B, 512 x expansion]` average-pooled features (before `fc`).
    pub fn pooled(&self, images: Tensor<4>) -> Tensor<2> {
        let x = relu(self.bn1.forward(self.conv1.forward(images)));
        let mut x = self.maxpool.forward(x);
        for block in [&self.layer1, &self.layer2, &self.layer3, &self.layer4]
            .into_iter()
            .flatten()
        {
            x = block.forward(x);
        }
        let [b, c, h, w] = x.dims();
        x.reshape([b, c, h * w]).mean_dim(2).reshape([b, c])
    }

    /// `[B, 3, H, W]` images to `[B, num_outputs]`.
    pub fn forward(&self, images: Tensor<4>) -> Tensor<2> {
        self.fc.forward(self.pooled(images))
    }
}

impl ResidualBlock {
    /// `[B, C_in, H, W]` to `[B, C_out, H / stride, W / stride]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let (branch, downsample) = match self {
            ResidualBlock::Basic(b) => {
                let y = relu(b.bn1.forward(b.conv1.forward(x.clone())));
                (b.bn2.forward(b.conv2.forward(y)), &b.downsample)
            }
            ResidualBlock::Bottleneck(b) => {
                let y = relu(b.bn1.forward(b.conv1.forward(x.clone())));
                let y = relu(b.bn2.forward(b.conv2.forward(y)));
                (b.bn3.forward(b.conv3.forward(y)), &b.downsample)
            }
        };
        let shortcut = match downsample {
            Some(d) => d.bn.forward(d.conv.forward(x)),
            None => x,
        };
        relu(branch + shortcut)
    }
}
