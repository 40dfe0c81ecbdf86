//! ConvNeXt inference over channels-last buffers (torchvision's ConvNeXt, eval mode).

mod weights;

pub use weights::{
    BlockWeights, ConvNeXtWeights, ConvWeights, DownsampleWeights, LinearWeights, NormWeights,
};
