//! The image backbone of the fast path: ConvNeXts through the kernels' executor, ResNets through
//! Burn; and the extraction of a Burn [`ConvNeXt`]'s weights.

use burn::nn::conv::Conv2d;
use burn::prelude::*;
use egopat3d_kernels::Precision;
use egopat3d_kernels::convnext::{BlockWeights, ConvNeXtWeights, ConvWeights, DownsampleWeights};

use super::extract::{self, values};
use crate::backbone::convnext::CnBlock;
use crate::backbone::{Backbone, ConvNeXt};
use crate::error::ModelError;

/// psi: images -> v_t.
#[derive(Debug, Clone)]
pub(crate) enum FastBackbone {
    /// A ConvNeXt on the kernels' channels-last executor.
    Kernels(Box<egopat3d_kernels::convnext::ConvNeXt>),
    /// Any other backbone, run by Burn.
    Burn(Box<Backbone>),
}

impl FastBackbone {
    /// The fast form of `backbone` (moved in: a ConvNeXt's weights are read without a copy).
    pub(crate) fn new(backbone: Backbone, precision: Precision) -> Result<Self, ModelError> {
        match backbone {
            Backbone::ConvNeXt(net) => {
                let weights = convnext_weights(net)?;
                egopat3d_kernels::convnext::ConvNeXt::new(weights, precision)
                    .map(|net| Self::Kernels(Box::new(net)))
                    .map_err(|e| extract::kernel_error("rgb_backbone", e))
            }
            resnet @ Backbone::ResNet(_) => Ok(Self::Burn(Box::new(resnet))),
        }
    }

    /// `image` [B, 3, H, W] -> v [B, D] on the host.
    pub(crate) fn forward(&self, image: &Tensor<4>) -> Result<Vec<f32>, ModelError> {
        match self {
            Self::Kernels(net) => {
                let [batch, _, height, width] = image.dims();
                let pixels = extract::input_values("image", image)?;
                net.forward(&pixels, batch, height, width)
                    .map_err(|e| extract::input_error("image", e.to_string()))
            }
            Self::Burn(net) => extract::input_values("image", &net.forward(image.clone())),
        }
    }
}

/// A Burn ConvNeXt's weights as the kernels' plain buffers (Burn's = torchvision's layouts),
/// moved out of the module (the pointwise layers' without a copy).
pub fn convnext_weights(net: ConvNeXt) -> Result<ConvNeXtWeights, ModelError> {
    let out_channels = |conv: &Conv2d| conv.weight.val().dims()[0];
    let mut dims = vec![out_channels(&net.stem.conv)];
    dims.extend(net.downsamples.iter().map(|d| out_channels(&d.conv)));
    let dims: [usize; 4] = dims.try_into().map_err(|d: Vec<usize>| {
        extract::weights_error(
            "rgb_backbone",
            format!("expected 4 stages, found {}", d.len()),
        )
    })?;
    let ConvNeXt {
        stem,
        stages,
        downsamples,
        norm,
        head,
    } = net;
    let stages = stages
        .into_iter()
        .enumerate()
        .map(|(s, stage)| {
            stage
                .into_iter()
                .enumerate()
                .map(|(b, block)| block_weights(&format!("rgb_backbone.stages.{s}.{b}"), block))
                .collect()
        })
        .collect::<Result<_, _>>()?;
    let downsamples = downsamples
        .iter()
        .enumerate()
        .map(|(i, down)| {
            let what = format!("rgb_backbone.downsamples.{i}");
            Ok(DownsampleWeights {
                norm: extract::layer_norm(&format!("{what}.norm"), &down.norm)?,
                conv: conv(&format!("{what}.conv"), &down.conv)?,
            })
        })
        .collect::<Result<_, ModelError>>()?;
    Ok(ConvNeXtWeights {
        dims,
        stem_conv: conv("rgb_backbone.stem.conv", &stem.conv)?,
        stem_norm: extract::layer_norm("rgb_backbone.stem.norm", &stem.norm)?,
        stages,
        downsamples,
        norm: extract::layer_norm("rgb_backbone.norm", &norm)?,
        head: extract::linear("rgb_backbone.head", head)?,
    })
}

/// One block: depthwise conv, LayerNorm, the two pointwise Linears and the layer scale.
fn block_weights(what: &str, block: CnBlock) -> Result<BlockWeights, ModelError> {
    Ok(BlockWeights {
        dwconv: conv(&format!("{what}.dwconv"), &block.dwconv)?,
        norm: extract::layer_norm(&format!("{what}.norm"), &block.norm)?,
        pwconv1: extract::linear(&format!("{what}.pwconv1"), block.pwconv1)?,
        pwconv2: extract::linear(&format!("{what}.pwconv2"), block.pwconv2)?,
        layer_scale: values(&format!("{what}.layer_scale"), &block.layer_scale.val())?,
    })
}

/// A convolution's weight `[Cout, Cin / groups, kh, kw]` and bias (zeros when it has none).
fn conv(what: &str, conv: &Conv2d) -> Result<ConvWeights, ModelError> {
    let weight = conv.weight.val();
    let bias = match &conv.bias {
        Some(b) => values(&format!("{what}.bias"), &b.val())?,
        None => vec![0.0; weight.dims()[0]],
    };
    Ok(ConvWeights {
        weight: values(&format!("{what}.weight"), &weight)?,
        bias,
    })
}
