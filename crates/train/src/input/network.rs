//! One batch through the configured network: frames and landmarks for the RGB network, drawn
//! points (and motion vectors) for the point-cloud one.

use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::loss::ClipTargets;
use egopat3d_model::network::Network;
use egopat3d_model::output::ClipOutput;
use egopat3d_model::pointconv::PointConvConfig;
use egopat3d_runtime::config::{self, ExperimentConfig};
use egopat3d_runtime::model_config;

use super::{ClipLoader, PointLoader, collate, collate_points};
use crate::error::{Result, TrainError};

/// The input pipeline of `model.network`.
pub enum Inputs<'a> {
    /// Frames through the caches.
    Rgb(ClipLoader<'a>),
    /// Point clouds (+ motion) from the v1 file, and the backbone's config.
    PointCloud(PointLoader<'a>, PointConvConfig),
}

impl<'a> Inputs<'a> {
    /// The pipeline `config` asks for.
    pub fn new(dataset: &'a Dataset, cache: &'a Cache, config: &ExperimentConfig) -> Result<Self> {
        Ok(match config.model.network {
            config::Network::Rgb => Inputs::Rgb(ClipLoader::new(dataset, cache, config)),
            config::Network::PointCloud => Inputs::PointCloud(
                PointLoader::new(dataset, config)?,
                model_config::pointcloud_model_config(config).pointconv,
            ),
        })
    }

    /// `net` on `clips` (each with its index in its split, which seeds its point draw) padded to
    /// at least `padded` frames, in `epoch`: the head scores, the loss targets and each clip's
    /// per-frame ground truth on the host.
    pub fn forward(
        &mut self,
        net: &Network,
        clips: &[(usize, &Clip)],
        (epoch, padded): (usize, usize),
        config: &ExperimentConfig,
        device: &Device,
    ) -> Result<(ClipOutput, ClipTargets, Vec<Vec<[f64; 3]>>)> {
        match (self, net) {
            (Inputs::Rgb(loader), Network::Rgb(model)) => {
                let samples = clips
                    .iter()
                    .map(|(_, clip)| loader.load(clip))
                    .collect::<Result<Vec<_>>>()?;
                let refs: Vec<_> = samples.iter().collect();
                let input = collate(&refs, padded, config.input.size, device);
                let heads = model_config::heads(config);
                let output = model.forward_clip(input.frames, input.landmarks, heads)?;
                Ok((
                    output,
                    input.targets,
                    samples.into_iter().map(|s| s.target).collect(),
                ))
            }
            (Inputs::PointCloud(loader, pointconv), Network::PointCloud(model)) => {
                let samples = clips
                    .iter()
                    .map(|(index, clip)| loader.load(clip, *index, epoch))
                    .collect::<Result<Vec<_>>>()?;
                let refs: Vec<_> = samples.iter().collect();
                let shape = (padded, loader.points());
                let (input, targets) =
                    collate_points(&refs, shape, config.pointcloud.motion, device);
                let output = model.forward_clip(&input, pointconv)?;
                Ok((
                    output,
                    targets,
                    samples.into_iter().map(|s| s.target).collect(),
                ))
            }
            _ => Err(TrainError::WrongNetwork {
                expected: config.model.network,
            }),
        }
    }
}
