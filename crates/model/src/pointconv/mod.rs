//! PointConv (Wu et al. 2019) as EgoPAT3D's `pointconvbackbone` runs it, one frame's points
//! [N, 3] and colours [N, 3] -> a D-wide feature:
//!
//! ```text
//! P_0 (N, xyz + rgb) -> sa1: FPS 512, kNN 32, MLP 6-64-64-128,    h = 0.1 -> P_1 (512, 128)
//!                    -> sa2: FPS 128, kNN 64, MLP 131-128-128-256, h = 0.2 -> P_2 (128, 256)
//!                    -> sa3: all points,      MLP 259-256-512-1024, h = 0.4 -> f (1024)
//! ```
//!
//! Each level groups `[xyz - centroid, features]`, runs its MLP (1x1 conv, BN2d, ReLU), scales
//! every neighbour by `DensityNet` of its inverse Gaussian density (over all the level's points,
//! gathered, divided by the group's maximum) and sums the neighbours weighted by `WeightNet` of
//! the offsets (16 weights each) into Linear(16 C -> C), BN1d, ReLU. The geometry (FPS, kNN,
//! densities) depends on the coordinates only: [`geometry`] computes it on the CPU kernels or in
//! tensor operations.

pub mod backbone;
pub mod conv_stack;
pub mod geometry;
pub mod set_abstraction;

pub use backbone::{GlobalLevelConfig, LevelConfig, PointConvBackbone, PointConvConfig};
pub use geometry::{Geometry, GeometryEngine, LevelGeometry};

#[cfg(test)]
mod tests;
