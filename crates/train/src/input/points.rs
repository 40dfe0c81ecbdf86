//! The point-cloud rows' input pipeline: per step of a clip, `pointcloud.points` points drawn
//! from the stored cloud (seeded by run, epoch, clip and frame), the motion vector and the
//! ground truth; collated into a padded [`PointClip`] batch.

use burn::prelude::*;
use egopat3d_data::sensors::{DrawSeed, MOTION_FEATURES, PointCloudConfig};
use egopat3d_data::{Clip, Dataset, Layout};
use egopat3d_model::loss::ClipTargets;
use egopat3d_model::pointcloud::PointClip;
use egopat3d_runtime::config::ExperimentConfig;

use crate::error::{Result, TrainError};

/// One clip's point-cloud inputs.
#[derive(Debug, Clone)]
pub struct PointSample {
    /// Number of frames T.
    pub len: usize,
    /// T x N x 3 positions, metres.
    pub xyz: Vec<f32>,
    /// T x N x 3 colours.
    pub colour: Vec<f32>,
    /// T motion vectors (empty without the motion branch).
    pub motion: Vec<[f32; MOTION_FEATURES]>,
    /// T target points in each frame's camera, metres.
    pub target: Vec<[f64; 3]>,
}

/// Reads point-cloud clips of one v1 dataset as the config says.
pub struct PointLoader<'a> {
    dataset: &'a Dataset,
    cloud: PointCloudConfig,
    motion: bool,
    seed: u64,
}

impl<'a> PointLoader<'a> {
    /// A loader for `config`'s `[pointcloud]`; the dataset must be the EgoPAT3D (v1) layout,
    /// the only one with point clouds.
    pub fn new(dataset: &'a Dataset, config: &ExperimentConfig) -> Result<Self> {
        if dataset.layout() != Layout::V1 {
            return Err(TrainError::PointClouds {
                file: dataset.annotations_file().to_path_buf(),
            });
        }
        Ok(Self {
            dataset,
            cloud: config.pointcloud.sampling(),
            motion: config.pointcloud.motion,
            seed: config.train.seed,
        })
    }

    /// Points per frame.
    pub fn points(&self) -> usize {
        self.cloud.points
    }

    /// Loads `clip`, clip number `index` of its split, drawing its points for `epoch`.
    pub fn load(&self, clip: &Clip, index: usize, epoch: usize) -> Result<PointSample> {
        let target = self.dataset.ground_truth(clip)?;
        let seed = DrawSeed {
            seed: self.seed,
            epoch: epoch as u64,
            clip: index as u64,
        };
        let n = clip.len() * self.cloud.points * 3;
        let (mut xyz, mut colour) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for step in 0..clip.len() {
            let cloud = self
                .dataset
                .sampled_pointcloud(clip, step, &self.cloud, seed)?;
            xyz.extend(cloud.xyz);
            colour.extend(cloud.colour);
        }
        let motion = if self.motion {
            self.dataset.clip_motion(clip)?
        } else {
            Vec::new()
        };
        Ok(PointSample {
            len: clip.len(),
            xyz,
            colour,
            motion,
            target,
        })
    }
}

/// Pads `samples` to `padded` frames (at least the longest) of `points` points and puts them on
/// `device`: the clip batch and the loss targets.
pub fn collate_points(
    samples: &[&PointSample],
    (padded, points): (usize, usize),
    motion: bool,
    device: &Device,
) -> (PointClip, ClipTargets) {
    let padded = samples.iter().map(|s| s.len).max().unwrap_or(1).max(padded);
    let b = samples.len();
    let frame = points * 3;
    let mut xyz = vec![0.0f32; b * padded * frame];
    let mut colour = vec![0.0f32; b * padded * frame];
    let mut moves = vec![0.0f32; b * padded * MOTION_FEATURES];
    let mut target = vec![0.0f32; b * padded * 3];
    for (i, s) in samples.iter().enumerate() {
        let at = i * padded;
        xyz[at * frame..(at + s.len) * frame].copy_from_slice(&s.xyz);
        colour[at * frame..(at + s.len) * frame].copy_from_slice(&s.colour);
        for (t, m) in s.motion.iter().enumerate() {
            let f = (at + t) * MOTION_FEATURES;
            moves[f..f + MOTION_FEATURES].copy_from_slice(m);
        }
        for (t, p) in s.target.iter().enumerate() {
            for (c, v) in p.iter().enumerate() {
                target[(at + t) * 3 + c] = *v as f32;
            }
        }
    }
    let points4 = |data: Vec<f32>| {
        Tensor::<4>::from_data(TensorData::new(data, [b, padded, points, 3]), device)
    };
    let tensor3 = |data: Vec<f32>, c: usize| {
        Tensor::<3>::from_data(TensorData::new(data, [b, padded, c]), device)
    };
    (
        PointClip {
            xyz: points4(xyz),
            colour: points4(colour),
            motion: motion.then(|| tensor3(moves, MOTION_FEATURES)),
        },
        ClipTargets {
            xyz: tensor3(target, 3),
            hand: Tensor::zeros([b, padded, 2], device),
            lengths: samples.iter().map(|s| s.len).collect(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(len: usize, points: usize, base: f32) -> PointSample {
        PointSample {
            len,
            xyz: (0..len * points * 3).map(|i| base + i as f32).collect(),
            colour: vec![0.5; len * points * 3],
            motion: (0..len)
                .map(|t| [base + t as f32; MOTION_FEATURES])
                .collect(),
            target: (0..len).map(|t| [t as f64, base as f64, 1.0]).collect(),
        }
    }

    #[test]
    fn pads_frames_with_zeros_and_keeps_lengths() {
        let device = Device::flex();
        let (a, b) = (sample(1, 2, 10.0), sample(2, 2, 20.0));
        let (clip, targets) = collate_points(&[&a, &b], (1, 2), true, &device);
        assert_eq!(clip.xyz.dims(), [2, 2, 2, 3]);
        assert_eq!(targets.lengths, vec![1, 2]);
        let xyz = clip.xyz.into_data().try_to_vec::<f32>().unwrap();
        // Clip 0: one real frame (6 numbers from 10), then a zero frame; clip 1 from 20.
        assert_eq!(&xyz[..2], &[10.0, 11.0]);
        assert!(xyz[6..12].iter().all(|v| *v == 0.0));
        assert_eq!(xyz[12], 20.0);
        let motion = clip
            .motion
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(motion[MOTION_FEATURES], 0.0);
        assert_eq!(motion[3 * MOTION_FEATURES], 21.0);
        let (_, without) = collate_points(&[&a], (1, 2), false, &device);
        assert_eq!(without.lengths, vec![1]);
    }
}
