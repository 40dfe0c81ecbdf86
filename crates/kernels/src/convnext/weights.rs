//! A ConvNeXt's weights as plain buffers in Burn's (= torchvision's) layouts.

use crate::linear::LinearWeights;

/// A convolution's weights: `weight` `[Cout, Cin / groups, kh, kw]`, `bias` `[Cout]`.
#[derive(Debug, Clone, Default)]
pub struct ConvWeights {
    /// `[Cout, Cin / groups, kh, kw]`.
    pub weight: Vec<f32>,
    /// `[Cout]`.
    pub bias: Vec<f32>,
}

/// A LayerNorm's affine parameters, `[C]` each (epsilon 1e-6, torchvision's ConvNeXt).
#[derive(Debug, Clone, Default)]
pub struct NormWeights {
    /// Scale.
    pub gamma: Vec<f32>,
    /// Shift.
    pub beta: Vec<f32>,
}

/// One ConvNeXt block (torchvision `CNBlock`) of `C` channels.
#[derive(Debug, Clone, Default)]
pub struct BlockWeights {
    /// Depthwise 7x7: `[C, 1, 7, 7]`, `[C]`.
    pub dwconv: ConvWeights,
    /// LayerNorm over channels.
    pub norm: NormWeights,
    /// Linear(C -> 4C).
    pub pwconv1: LinearWeights,
    /// Linear(4C -> C).
    pub pwconv2: LinearWeights,
    /// Per-channel branch scale, `[C]`.
    pub layer_scale: Vec<f32>,
}

/// A downsampling layer: LayerNorm(C), then Conv2d(C -> C', 2x2, stride 2) `[C', C, 2, 2]`.
#[derive(Debug, Clone, Default)]
pub struct DownsampleWeights {
    /// LayerNorm over channels.
    pub norm: NormWeights,
    /// The 2x2/2 convolution.
    pub conv: ConvWeights,
}

/// A whole ConvNeXt feature extractor (torchvision layout, classifier Linear replaced).
#[derive(Debug, Clone, Default)]
pub struct ConvNeXtWeights {
    /// Channels of the four stages.
    pub dims: [usize; 4],
    /// Stem `Conv2d(3 -> dims[0], 4x4, stride 4)`: `[dims[0], 3, 4, 4]`.
    pub stem_conv: ConvWeights,
    /// Stem `LayerNorm(dims[0])`.
    pub stem_norm: NormWeights,
    /// The blocks of each stage.
    pub stages: Vec<Vec<BlockWeights>>,
    /// The three downsampling layers between stages.
    pub downsamples: Vec<DownsampleWeights>,
    /// `LayerNorm(dims[3])` on the pooled feature (`classifier.0`).
    pub norm: NormWeights,
    /// The last `Linear(dims[3] -> outputs)` (`classifier.2`).
    pub head: LinearWeights,
}
