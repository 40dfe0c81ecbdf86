//! `pointconvbackbone`: three density set abstractions, sa1 and sa2 on farthest-point centroids
//! with k nearest neighbours, sa3 over all remaining points -> one feature per frame.

use burn::prelude::*;

use super::geometry::{Geometry, GeometryEngine};
use super::set_abstraction::SetAbstraction;
use crate::error::{ModelError, check_shape};

/// A sampled level: `npoint` centroids, `nsample` neighbours each, MLP widths, bandwidth.
#[derive(Config, Debug)]
pub struct LevelConfig {
    /// Centroids chosen by farthest point sampling.
    pub npoint: usize,
    /// Neighbours per centroid (kNN).
    pub nsample: usize,
    /// The MLP's output channels.
    pub mlp: Vec<usize>,
    /// Gaussian kernel bandwidth of the density, metres.
    pub bandwidth: f64,
}

/// The level that groups all points.
#[derive(Config, Debug)]
pub struct GlobalLevelConfig {
    /// The MLP's output channels; the last is the frame feature's width.
    pub mlp: Vec<usize>,
    /// Gaussian kernel bandwidth of the density, metres.
    pub bandwidth: f64,
}

/// Config section `[pointconv]`: the backbone's shape; defaults are the reference's.
#[derive(Config, Debug)]
pub struct PointConvConfig {
    /// Features per input point besides xyz (3: the colour).
    #[config(default = 3)]
    pub point_features: usize,
    /// sa1: 512 centroids, 32 neighbours, 64-64-128, bandwidth 0.1.
    #[config(default = "LevelConfig::new(512, 32, vec![64, 64, 128], 0.1)")]
    pub sa1: LevelConfig,
    /// sa2: 128 centroids, 64 neighbours, 128-128-256, bandwidth 0.2.
    #[config(default = "LevelConfig::new(128, 64, vec![128, 128, 256], 0.2)")]
    pub sa2: LevelConfig,
    /// sa3: all points, 256-512-1024, bandwidth 0.4.
    #[config(default = "GlobalLevelConfig::new(vec![256, 512, 1024], 0.4)")]
    pub sa3: GlobalLevelConfig,
    /// Apply the sigmoid `DensityNet` was written to end in (`pointconv.density_sigmoid`). The
    /// reference never applies it (`if i == len(self.mlp_convs)` is never true): ReLU after
    /// every layer. Off by default, as the reference runs.
    #[config(default = false)]
    pub density_sigmoid: bool,
    /// Where sampling, grouping and density are computed (`pointconv.geometry`).
    #[config(default = "GeometryEngine::Kernels")]
    pub geometry: GeometryEngine,
}

/// The backbone, in the reference's field names.
#[derive(Module, Debug)]
pub struct PointConvBackbone {
    /// First level.
    pub sa1: SetAbstraction,
    /// Second level.
    pub sa2: SetAbstraction,
    /// Global level.
    pub sa3: SetAbstraction,
}

impl PointConvConfig {
    /// A CPU-scale backbone of the same structure: 128 / 32 centroids, 16 neighbours, widths
    /// 16-16-32, 32-32-64, 64-128-`width`.
    pub fn cpu_scale(width: usize) -> Self {
        Self::new()
            .with_sa1(LevelConfig::new(128, 16, vec![16, 16, 32], 0.1))
            .with_sa2(LevelConfig::new(32, 16, vec![32, 32, 64], 0.2))
            .with_sa3(GlobalLevelConfig::new(vec![64, 128, width], 0.4))
    }

    /// The width of the frame feature (sa3's last channel count).
    pub fn width(&self) -> usize {
        self.sa3.mlp.last().copied().unwrap_or(0)
    }

    /// Checks that every MLP has layers.
    pub fn validate(&self) -> Result<(), ModelError> {
        for (key, mlp) in [
            ("pointconv.sa1.mlp", &self.sa1.mlp),
            ("pointconv.sa2.mlp", &self.sa2.mlp),
            ("pointconv.sa3.mlp", &self.sa3.mlp),
        ] {
            if mlp.is_empty() || mlp.contains(&0) {
                return Err(ModelError::Config {
                    key,
                    reason: format!("need at least one layer of positive width, got {mlp:?}"),
                });
            }
        }
        Ok(())
    }

    /// Builds the backbone.
    pub fn init(&self, device: &Device) -> Result<PointConvBackbone, ModelError> {
        self.validate()?;
        let last = |mlp: &[usize]| mlp[mlp.len() - 1];
        let level = |input: usize, mlp: &[usize]| {
            SetAbstraction::new(3 + input, mlp, self.density_sigmoid, device)
        };
        Ok(PointConvBackbone {
            sa1: level(self.point_features, &self.sa1.mlp),
            sa2: level(last(&self.sa1.mlp), &self.sa2.mlp),
            sa3: level(last(&self.sa2.mlp), &self.sa3.mlp),
        })
    }
}

impl PointConvBackbone {
    /// Points [B, N, 3] and their features [B, N, F] -> the frame feature [B, D], with the
    /// geometry computed as `config` says.
    pub fn forward(
        &self,
        xyz: Tensor<3>,
        features: Tensor<3>,
        config: &PointConvConfig,
    ) -> Result<Tensor<2>, ModelError> {
        let [batch, n, _] = xyz.dims();
        check_shape(
            "point xyz",
            &xyz.dims(),
            &[None, None, Some(3)],
            "[B, N, 3]",
        )?;
        check_shape(
            "point features",
            &features.dims(),
            &[Some(batch), Some(n), Some(config.point_features)],
            "[B, N, F] (B, N as the xyz; F = pointconv.point_features)",
        )?;
        let geometry = Geometry::compute(xyz, config, config.geometry)?;
        Ok(self.forward_geometry(features, &geometry))
    }

    /// The same from geometry computed beforehand.
    pub fn forward_geometry(&self, features: Tensor<3>, geometry: &Geometry) -> Tensor<2> {
        let [l1, l2, l3] = &geometry.levels;
        let x = self.sa1.forward(features, l1);
        let x = self.sa2.forward(x, l2);
        self.sa3.forward(x, l3).squeeze_dim::<2>(1)
    }
}
