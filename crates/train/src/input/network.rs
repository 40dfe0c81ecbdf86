//! One batch through the configured network: frames and landmarks for the RGB network, drawn
//! points (and motion vectors) for the point-cloud one, all of them for EgoPAT3Dv2_Full.

use burn::prelude::*;
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::loss::ClipTargets;
use egopat3d_model::network::Network;
use egopat3d_model::output::ClipOutput;
use egopat3d_model::pointcloud::PointClip;
use egopat3d_model::pointconv::PointConvConfig;
use egopat3d_runtime::config::{self, ExperimentConfig};
use egopat3d_runtime::model_config;

use super::{ClipBatch, ClipLoader, ClipSample, PointLoader, collate, collate_points};
use crate::error::{Result, TrainError};

/// A batch's head scores, loss targets and each clip's per-frame ground truth on the host.
pub type Forwarded = (ClipOutput, ClipTargets, Vec<Vec<[f64; 3]>>);

/// The input pipeline of `model.network`.
pub enum Inputs<'a> {
    /// Frames through the caches.
    Rgb(ClipLoader<'a>),
    /// Point clouds (+ motion) from the v1 file, and the backbone's config.
    PointCloud(PointLoader<'a>, PointConvConfig),
    /// Both, for EgoPAT3Dv2_Full.
    Full(ClipLoader<'a>, PointLoader<'a>),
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
            config::Network::Full => Inputs::Full(
                ClipLoader::new(dataset, cache, config),
                PointLoader::new(dataset, config)?,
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
    ) -> Result<Forwarded> {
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
            (Inputs::Full(frames, points), Network::Rgb(model)) if model.pointcloud.is_some() => {
                let (input, cloud, samples) =
                    full_batch((frames, points), clips, (epoch, padded), config, device)?;
                let heads = model_config::heads(config);
                let output =
                    model.forward_full_clip(input.frames, input.landmarks, &cloud, heads)?;
                Ok((
                    output,
                    input.targets,
                    samples.into_iter().map(|s| s.target).collect(),
                ))
            }
            _ => Err(TrainError::WrongNetwork {
                expected: config.model.network,
            }),
        }
    }
}

/// EgoPAT3Dv2_Full's inputs of `clips` (each with its index in its split) padded to at least
/// `padded` frames in `epoch`: the frame batch with its loss targets, the point clouds (+ motion)
/// and the clips' frame samples (hand positions and ground truth on the host).
pub fn full_batch(
    (frames, points): (&mut ClipLoader, &PointLoader),
    clips: &[(usize, &Clip)],
    (epoch, padded): (usize, usize),
    config: &ExperimentConfig,
    device: &Device,
) -> Result<(ClipBatch, PointClip, Vec<ClipSample>)> {
    let samples = clips
        .iter()
        .map(|(_, clip)| frames.load(clip))
        .collect::<Result<Vec<_>>>()?;
    let clouds = clips
        .iter()
        .map(|(index, clip)| points.load(clip, *index, epoch))
        .collect::<Result<Vec<_>>>()?;
    let refs: Vec<_> = samples.iter().collect();
    let input = collate(&refs, padded, config.input.size, device);
    let refs: Vec<_> = clouds.iter().collect();
    let (cloud, _) = collate_points(
        &refs,
        (padded, points.points()),
        config.pointcloud.motion,
        device,
    );
    Ok((input, cloud, samples))
}
