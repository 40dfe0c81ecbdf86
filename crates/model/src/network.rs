//! Any network of Table I as one module: the RGB model (EgoPAT3Dv2, its ablations and baselines)
//! or EgoPAT3D's point-cloud model, so that training, checkpoints and testing take either.

use burn::prelude::*;

use crate::model::Egopat3dNet;
use crate::pointcloud::PointCloudNet;

/// A network of Table I.
// Built once per run and moved rarely, so the variants' size gap is harmless (and the Module
// derive does not see through a Box).
#[allow(clippy::large_enum_variant)]
#[derive(Module, Debug)]
pub enum Network {
    /// Frames (+ hand landmarks).
    Rgb(Egopat3dNet),
    /// Point clouds (+ motion).
    PointCloud(PointCloudNet),
}

impl Network {
    /// Trainable parameters as PyTorch counts them (BatchNorm running statistics excluded).
    pub fn parameter_count(&self) -> usize {
        match self {
            Network::Rgb(net) => net.parameter_count(),
            Network::PointCloud(net) => net.parameter_count(),
        }
    }
}
