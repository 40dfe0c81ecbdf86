//! Sampling, grouping and density of each set-abstraction level: functions of the input
//! coordinates only (no weights, no gradient), computed once per frame either on the CPU kernels
//! (`egopat3d_kernels::pointcloud`) or, as the reference does, in tensor operations on the device.

use burn::prelude::*;
use egopat3d_kernels::pointcloud::{farthest_point_sample, inverse_density, nearest_neighbours};
use serde::{Deserialize, Serialize};

use super::backbone::PointConvConfig;
use crate::error::ModelError;

/// Where the geometry is computed (`pointconv.geometry`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GeometryEngine {
    /// The CPU kernels: blocked AVX-512 density, vectorised FPS, parallel kNN (the default).
    Kernels,
    /// Tensor operations as the reference's `pointconv_util.py` (N x N distance matrices on the
    /// device; the parity reference for the kernels).
    Burn,
}

/// One level's sampled centroids, neighbourhoods and density scales, for a batch of frames.
#[derive(Debug, Clone)]
pub struct LevelGeometry {
    /// The sampled centroids (`new_xyz`), [B, S, 3]; the next level's points.
    pub centroids: Tensor<3>,
    /// Neighbour indices into the level's points flattened over the batch (`b * N + j`), [B S K];
    /// `None` when the level groups all points (S = 1, K = N).
    pub neighbours: Option<Tensor<1, Int>>,
    /// Neighbour minus centroid (`grouped_xyz_norm`), [B, S, K, 3].
    pub offsets: Tensor<4>,
    /// Inverse density of each neighbour over its maximum in the group, [B, S, K, 1].
    pub density: Tensor<4>,
}

/// The three levels of a batch of frames.
#[derive(Debug, Clone)]
pub struct Geometry {
    /// sa1, sa2, sa3 (the last groups all points).
    pub levels: [LevelGeometry; 3],
}

impl Geometry {
    /// The geometry of point clouds `xyz` [B, N, 3] for the backbone `config`.
    pub fn compute(
        xyz: Tensor<3>,
        config: &PointConvConfig,
        engine: GeometryEngine,
    ) -> Result<Self, ModelError> {
        let [_, n, _] = xyz.dims();
        let s1 = config.sa1.npoint;
        for (what, points, level) in [("sa1", n, &config.sa1), ("sa2", s1, &config.sa2)] {
            if level.nsample == 0 || level.nsample > points || level.npoint == 0 {
                return Err(ModelError::Config {
                    key: "pointconv",
                    reason: format!(
                        "{what} samples {} centroids with {} neighbours from {points} points; need \
                         at least one centroid and 1..={points} neighbours",
                        level.npoint, level.nsample
                    ),
                });
            }
        }
        Ok(match engine {
            GeometryEngine::Kernels => kernels(xyz, config)?,
            GeometryEngine::Burn => {
                let l1 = burn_level(
                    xyz,
                    config.sa1.npoint,
                    config.sa1.nsample,
                    config.sa1.bandwidth,
                );
                let l2 = burn_level(
                    l1.centroids.clone(),
                    config.sa2.npoint,
                    config.sa2.nsample,
                    config.sa2.bandwidth,
                );
                let l3 = burn_all(l2.centroids.clone(), config.sa3.bandwidth);
                Geometry {
                    levels: [l1, l2, l3],
                }
            }
        })
    }
}

/// The reference's `square_distance`: |a|^2 + |b|^2 - 2 a.b, [B, S, 3] x [B, N, 3] -> [B, S, N].
fn square_distance(a: Tensor<3>, b: Tensor<3>) -> Tensor<3> {
    let [batch, s, _] = a.dims();
    let [_, n, _] = b.dims();
    let cross = a.clone().matmul(b.clone().swap_dims(1, 2)) * -2.0;
    cross
        + a.powi_scalar(2).sum_dim(2).reshape([batch, s, 1])
        + b.powi_scalar(2).sum_dim(2).reshape([batch, 1, n])
}

/// The reference's `compute_density` inverted, [B, N, 3] -> [B, N].
fn burn_inverse_density(xyz: Tensor<3>, bandwidth: f64) -> Tensor<2> {
    let d = square_distance(xyz.clone(), xyz);
    let gauss = (d * (-1.0 / (2.0 * bandwidth * bandwidth))).exp() / (2.5 * bandwidth);
    gauss.mean_dim(2).squeeze_dim::<2>(2).recip()
}

/// The reference's `farthest_point_sample`, [B, N, 3] -> [B, S].
fn burn_fps(xyz: &Tensor<3>, npoint: usize) -> Tensor<2, Int> {
    let [batch, n, _] = xyz.dims();
    let device = xyz.device();
    let mut distance = Tensor::<2>::full([batch, n], 1e10, &device);
    let mut farthest = Tensor::<2, Int>::zeros([batch, 1], &device);
    let mut chosen = Vec::with_capacity(npoint);
    for _ in 0..npoint {
        chosen.push(farthest.clone());
        let index = farthest.clone().unsqueeze_dim::<3>(2).expand([batch, 1, 3]);
        let centre = xyz.clone().gather(1, index);
        let d = (xyz.clone() - centre)
            .powi_scalar(2)
            .sum_dim(2)
            .squeeze_dim::<2>(2);
        distance = distance.min_pair(d);
        farthest = distance.clone().argmax(1);
    }
    Tensor::cat(chosen, 1)
}

/// `[B, S]` (or `[B, S, K]` flattened) indices into `[B, N]` rows -> flat `b * N + j`.
fn flat_indices<const R: usize>(index: Tensor<R, Int>, n: usize) -> Tensor<1, Int> {
    let dims = index.dims();
    let batch = dims[0];
    let per = index.shape().num_elements() / batch.max(1);
    let device = index.device();
    let offsets = Tensor::<1, Int>::arange(0..batch as i64, &device).mul_scalar(n as i64);
    let offsets = offsets.reshape([batch, 1]).expand([batch, per]);
    (index.reshape([batch, per]) + offsets).reshape([batch * per])
}

/// Rows of `values` [B, N, C] at flat indices -> [B * len / B, C] reshaped by the caller.
fn gather_rows(values: Tensor<3>, flat: Tensor<1, Int>) -> Tensor<2> {
    let [batch, n, c] = values.dims();
    values.reshape([batch * n, c]).select(0, flat)
}

/// A sampled level on tensors: FPS, kNN by `topk`, density gathered and scaled.
fn burn_level(xyz: Tensor<3>, npoint: usize, nsample: usize, bandwidth: f64) -> LevelGeometry {
    let [batch, n, _] = xyz.dims();
    let inverse = burn_inverse_density(xyz.clone(), bandwidth);
    let centres = flat_indices(burn_fps(&xyz, npoint), n);
    let centroids = gather_rows(xyz.clone(), centres).reshape([batch, npoint, 3]);
    let distance = square_distance(centroids.clone(), xyz.clone());
    let (_, nearest) = distance.neg().topk_with_indices(nsample, 2);
    let neighbours = flat_indices(nearest, n);
    let grouped = gather_rows(xyz, neighbours.clone()).reshape([batch, npoint, nsample, 3]);
    let offsets = grouped - centroids.clone().unsqueeze_dim::<4>(2);
    let density = inverse
        .reshape([batch * n, 1])
        .select(0, neighbours.clone())
        .reshape([batch, npoint, nsample, 1]);
    let density = density.clone() / density.max_dim(2);
    LevelGeometry {
        centroids,
        neighbours: Some(neighbours),
        offsets,
        density,
    }
}

/// The grouping-all level: centred on the mean, every point a neighbour.
fn burn_all(xyz: Tensor<3>, bandwidth: f64) -> LevelGeometry {
    let [batch, n, _] = xyz.dims();
    let density = burn_inverse_density(xyz.clone(), bandwidth).reshape([batch, 1, n, 1]);
    let centroids = xyz.clone().mean_dim(1);
    let offsets = (xyz - centroids.clone()).unsqueeze_dim::<4>(1);
    LevelGeometry {
        centroids,
        neighbours: None,
        offsets,
        density: density.clone() / density.max_dim(2),
    }
}

/// One frame's level on the host: centroids [S, 3], neighbours [S, K], offsets, density.
struct HostLevel {
    centroids: Vec<f32>,
    neighbours: Vec<u32>,
    offsets: Vec<f32>,
    density: Vec<f32>,
}

/// All levels on the CPU kernels, frame by frame, uploaded as tensors.
fn kernels(xyz: Tensor<3>, config: &PointConvConfig) -> Result<Geometry, ModelError> {
    let [batch, n, _] = xyz.dims();
    let device = xyz.device();
    let data = xyz
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| ModelError::Input {
            what: "point coordinates",
            reason: format!("{e:?}"),
        })?;
    let mut frames: Vec<[HostLevel; 3]> = Vec::with_capacity(batch);
    for frame in data.chunks_exact(3 * n) {
        let l1 = host_level(
            frame,
            config.sa1.npoint,
            config.sa1.nsample,
            config.sa1.bandwidth,
        )?;
        let l2 = host_level(
            &l1.centroids,
            config.sa2.npoint,
            config.sa2.nsample,
            config.sa2.bandwidth,
        )?;
        let l3 = host_all(&l2.centroids, config.sa3.bandwidth)?;
        frames.push([l1, l2, l3]);
    }
    let sizes = [
        (n, config.sa1.npoint, config.sa1.nsample),
        (config.sa1.npoint, config.sa2.npoint, config.sa2.nsample),
        (config.sa2.npoint, 1, config.sa2.npoint),
    ];
    let levels = core::array::from_fn(|l| {
        let (points, s, k) = sizes[l];
        let collect = |part: fn(&HostLevel) -> &Vec<f32>| -> Vec<f32> {
            frames
                .iter()
                .flat_map(|f| part(&f[l]).iter().copied())
                .collect()
        };
        let float = |values: Vec<f32>, shape: Vec<usize>| {
            Tensor::<1>::from_data(
                TensorData::new(values, [shape.iter().product::<usize>()]),
                &device,
            )
        };
        let neighbours = (l < 2).then(|| {
            let flat: Vec<i64> = frames
                .iter()
                .enumerate()
                .flat_map(|(b, f)| {
                    f[l].neighbours
                        .iter()
                        .map(move |&j| (b * points) as i64 + i64::from(j))
                })
                .collect();
            Tensor::<1, Int>::from_data(TensorData::new(flat, [batch * s * k]), &device)
        });
        LevelGeometry {
            centroids: float(collect(|h| &h.centroids), vec![batch * s * 3]).reshape([batch, s, 3]),
            neighbours,
            offsets: float(collect(|h| &h.offsets), vec![batch * s * k * 3])
                .reshape([batch, s, k, 3]),
            density: float(collect(|h| &h.density), vec![batch * s * k]).reshape([batch, s, k, 1]),
        }
    });
    Ok(Geometry { levels })
}

fn kernel_error(e: egopat3d_kernels::KernelError) -> ModelError {
    ModelError::Input {
        what: "point cloud",
        reason: e.to_string(),
    }
}

/// One frame's sampled level on the kernels.
fn host_level(
    xyz: &[f32],
    npoint: usize,
    nsample: usize,
    bandwidth: f64,
) -> Result<HostLevel, ModelError> {
    let n = xyz.len() / 3;
    let mut inverse = vec![0.0; n];
    inverse_density(xyz, bandwidth as f32, &mut inverse).map_err(kernel_error)?;
    let mut centres = vec![0u32; npoint];
    farthest_point_sample(xyz, &mut centres).map_err(kernel_error)?;
    let centroids: Vec<f32> = centres
        .iter()
        .flat_map(|&i| xyz[3 * i as usize..][..3].iter().copied())
        .collect();
    let mut neighbours = vec![0u32; npoint * nsample];
    nearest_neighbours(xyz, &centroids, nsample, &mut neighbours).map_err(kernel_error)?;
    let mut offsets = Vec::with_capacity(3 * npoint * nsample);
    let mut density = Vec::with_capacity(npoint * nsample);
    for (centre, group) in centroids
        .chunks_exact(3)
        .zip(neighbours.chunks_exact(nsample))
    {
        for &j in group {
            let p = &xyz[3 * j as usize..][..3];
            offsets.extend([p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]]);
        }
        scaled_density(group.iter().map(|&j| inverse[j as usize]), &mut density);
    }
    Ok(HostLevel {
        centroids,
        neighbours,
        offsets,
        density,
    })
}

/// Appends the group's inverse densities over their maximum.
fn scaled_density(group: impl Iterator<Item = f32> + Clone, out: &mut Vec<f32>) {
    let top = group.clone().fold(f32::NEG_INFINITY, f32::max);
    out.extend(group.map(|v| v / top));
}

/// One frame's grouping-all level on the kernels (centred on the mean, as torch's f32 mean).
fn host_all(xyz: &[f32], bandwidth: f64) -> Result<HostLevel, ModelError> {
    let n = xyz.len() / 3;
    let mut inverse = vec![0.0; n];
    inverse_density(xyz, bandwidth as f32, &mut inverse).map_err(kernel_error)?;
    let centre: [f32; 3] = core::array::from_fn(|a| {
        (xyz.iter()
            .skip(a)
            .step_by(3)
            .map(|&v| f64::from(v))
            .sum::<f64>()
            / n as f64) as f32
    });
    let offsets = xyz
        .chunks_exact(3)
        .flat_map(|p| [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]])
        .collect();
    let mut density = Vec::with_capacity(n);
    scaled_density(inverse.iter().copied(), &mut density);
    Ok(HostLevel {
        centroids: centre.to_vec(),
        neighbours: Vec::new(),
        offsets,
        density,
    })
}
