//! ConvNeXt inference over channels-last buffers (torchvision's ConvNeXt, eval mode).

mod net;
mod weights;

pub use net::{ConvNeXt, Scratch, Timings};
pub use weights::{BlockWeights, ConvNeXtWeights, ConvWeights, DownsampleWeights, NormWeights};
