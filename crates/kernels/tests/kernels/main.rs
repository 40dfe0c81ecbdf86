//! The kernels' integration tests, one binary: ConvNeXt and the linear layers against Burn.

mod convnext;
mod linear;
