//! CPU kernels for the hot paths Burn's `flex` backend runs slowly: Linear layers with
//! weights packed once (f32 through `gemm`, bf16 through Intel AMX tiles where the CPU has them),
//! dense and depthwise convolution, LayerNorm and GELU over channels-last buffers, a ConvNeXt
//! built from them; for training, the backward passes of the depthwise convolution and LayerNorm,
//! ConvNeXt's channel MLP both ways and a one-pass Adam step; PointConv's point-cloud geometry
//! (FPS, kNN, kernel density); and the machine's measured limits the benches divide by. No Burn types here: callers hand weights in as plain
//! `f32` slices, and the model and hands crates check every kernel against Burn / tract in
//! parity tests.

pub mod activation;
pub mod adam;
pub mod buffer;
pub mod channel_mlp;
pub mod conv;
pub mod convnext;
pub mod depthwise;
pub mod depthwise_grad;
pub mod error;
mod lanes;
pub mod limits;
pub mod linear;
mod matmul;
pub mod norm;
pub mod norm_grad;
pub mod pointcloud;
pub mod precision;
#[cfg(test)]
mod test_values;
pub mod window;

pub use buffer::AlignedBuf;
pub use conv::Conv2d;
pub use depthwise::DepthwiseConv2d;
pub use error::KernelError;
pub use linear::{Epilogue, Fused, Linear, LinearWeights, Rows};
pub use norm::LayerNorm;
pub use precision::Precision;
