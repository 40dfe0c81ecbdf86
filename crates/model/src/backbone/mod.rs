//! Image backbones in torchvision layout: ConvNeXt-Tiny/Small/Base, ResNet-18/34/50/101/152 and
//! a CPU-scale ConvNeXt, each ending in a Linear that gives the visual feature `v_t`.

pub mod convnext;
pub mod keys;
mod name;
pub mod resnet;
pub mod stochastic_depth;

pub use convnext::{ConvNeXt, ConvNeXtConfig};
pub use keys::{
    ParamKey, parameter_count, parameter_keys, torchvision_ignored, torchvision_key_remap,
};
pub use name::{BackboneName, UnknownBackbone};
pub use resnet::{BlockKind, ResNet, ResNetConfig};

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Tensor};

/// Width of torchvision's ImageNet-1K classifier.
pub const IMAGENET_CLASSES: usize = 1000;

/// Configuration of a [`Backbone`].
#[derive(Config, Debug)]
pub struct BackboneConfig {
    /// The architecture.
    pub name: BackboneName,
    /// Width `D` of the last Linear that replaces torchvision's classifier Linear.
    pub out_dim: usize,
    /// Keep torchvision's 1000-class Linear instead (parameter-count parity); `out_dim` is ignored.
    pub classifier: bool,
    /// ConvNeXt stochastic-depth probability of the last block; `None`: torchvision's default
    /// for that model (tiny 0.1, small 0.4, base 0.5; 0 for `convnext_mini`). Ignored by ResNets.
    #[config(default = "None")]
    pub stochastic_depth_prob: Option<f64>,
}

/// A backbone: `[B, 3, H, W]` images to `[B, feature_dim]` features.
#[derive(Module, Debug)]
pub enum Backbone {
    /// A ConvNeXt.
    ConvNeXt(ConvNeXt),
    /// A ResNet.
    ResNet(ResNet),
}

impl BackboneConfig {
    /// Width of the features [`Backbone::forward`] returns (1000 with the classifier, else `out_dim`).
    pub fn feature_dim(&self) -> usize {
        if self.classifier {
            IMAGENET_CLASSES
        } else {
            self.out_dim
        }
    }

    /// Multiply-accumulates of one `size` x `size` image, where counted (the ConvNeXts).
    pub fn macs(&self, size: usize) -> Option<f64> {
        match self.architecture() {
            Architecture::ConvNeXt(config) => Some(config.macs(size)),
            Architecture::ResNet(_) => None,
        }
    }

    /// The architecture config this name stands for.
    pub fn architecture(&self) -> Architecture {
        let num_outputs = self.feature_dim();
        let convnext = |dims, depths, default_prob: f64| {
            let prob = self.stochastic_depth_prob.unwrap_or(default_prob);
            Architecture::ConvNeXt(
                ConvNeXtConfig::new(dims, depths, num_outputs).with_stochastic_depth_prob(prob),
            )
        };
        let resnet =
            |block, layers| Architecture::ResNet(ResNetConfig::new(block, layers, num_outputs));
        match self.name {
            BackboneName::ConvnextTiny => convnext([96, 192, 384, 768], [3, 3, 9, 3], 0.1),
            BackboneName::ConvnextSmall => convnext([96, 192, 384, 768], [3, 3, 27, 3], 0.4),
            BackboneName::ConvnextBase => convnext([128, 256, 512, 1024], [3, 3, 27, 3], 0.5),
            BackboneName::ConvnextMini => convnext([16, 32, 64, 128], [1, 1, 1, 1], 0.0),
            BackboneName::Resnet18 => resnet(BlockKind::Basic, [2, 2, 2, 2]),
            BackboneName::Resnet34 => resnet(BlockKind::Basic, [3, 4, 6, 3]),
            BackboneName::Resnet50 => resnet(BlockKind::Bottleneck, [3, 4, 6, 3]),
            BackboneName::Resnet101 => resnet(BlockKind::Bottleneck, [3, 4, 23, 3]),
            BackboneName::Resnet152 => resnet(BlockKind::Bottleneck, [3, 8, 36, 3]),
            BackboneName::ResnetMini => Architecture::ResNet(
                ResNetConfig::new(BlockKind::Bottleneck, [1, 1, 1, 1], num_outputs).with_width(8),
            ),
        }
    }

    /// Builds the backbone (parameters are initialized lazily, on first use).
    pub fn init(&self, device: &Device) -> Backbone {
        match self.architecture() {
            Architecture::ConvNeXt(config) => Backbone::ConvNeXt(config.init(device)),
            Architecture::ResNet(config) => Backbone::ResNet(config.init(device)),
        }
    }
}

/// The architecture config behind a [`BackboneName`].
#[derive(Debug, Clone)]
pub enum Architecture {
    /// A ConvNeXt.
    ConvNeXt(ConvNeXtConfig),
    /// A ResNet.
    ResNet(ResNetConfig),
}

impl Backbone {
    /// `[B, 3, H, W]` images (any H, W >= 32) to `[B, feature_dim]` features.
    pub fn forward(&self, images: Tensor<4>) -> Tensor<2> {
        match self {
            Backbone::ConvNeXt(net) => net.forward(images),
            Backbone::ResNet(net) => net.forward(images),
        }
    }

    /// Trainable parameters, counted like PyTorch's `parameters()` (see [`parameter_count`]).
    pub fn parameter_count(&self) -> usize {
        parameter_count(self)
    }

    /// Width of the features [`Backbone::forward`] returns.
    pub fn feature_dim(&self) -> usize {
        let head = match self {
            Backbone::ConvNeXt(net) => &net.head,
            Backbone::ResNet(net) => &net.fc,
        };
        head.weight.lazy_shape().dims::<2>()[1]
    }
}

#[cfg(test)]
mod tests;
