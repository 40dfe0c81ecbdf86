//! One frame's point cloud as the point-cloud models read it: `points` points drawn from the
//! stored cloud, xyz and colour as f32 rows.
//!
//! `random` is the reference's draw (`np.random.choice(P, points)`: uniform, with replacement)
//! from a generator seeded by (seed, epoch, clip, frame), so that a run repeats; `stored` takes
//! the stored points in order and needs exactly `points` of them (for parity with a reference
//! run on the same points).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::errors::{DataError, Result};
use crate::layout::Layout;
use crate::types::Clip;

/// How a frame's points are chosen (`pointcloud.sampling`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PointSampling {
    /// Uniform with replacement, seeded per (seed, epoch, clip, frame).
    Random,
    /// The stored points in order; their count must equal `pointcloud.points`.
    Stored,
}

/// Config section `[pointcloud]` of the data side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointCloudConfig {
    /// Points per frame (`pointcloud.points`; 8192 in the reference).
    pub points: usize,
    /// How they are chosen (`pointcloud.sampling`).
    pub sampling: PointSampling,
}

impl Default for PointCloudConfig {
    fn default() -> Self {
        Self {
            points: 8192,
            sampling: PointSampling::Random,
        }
    }
}

/// What seeds one frame's random draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DrawSeed {
    /// The run's seed.
    pub seed: u64,
    /// The epoch.
    pub epoch: u64,
    /// The clip's index in its split.
    pub clip: u64,
}

/// One frame's drawn points, each `points x 3` row-major f32.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledCloud {
    /// Positions in the frame's camera, metres.
    pub xyz: Vec<f32>,
    /// Colours as stored (RGB in [0, 1] as Open3D writes them).
    pub colour: Vec<f32>,
}

impl DrawSeed {
    /// The generator of step `step`'s draw: the four numbers mixed by SplitMix64.
    fn rng(self, step: usize) -> ChaCha8Rng {
        let mix = |state: u64, v: u64| {
            let mut z = (state ^ v).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        let state = [self.epoch, self.clip, step as u64]
            .into_iter()
            .fold(mix(0, self.seed), mix);
        ChaCha8Rng::seed_from_u64(state)
    }
}

impl Dataset {
    /// v1: step `step` of `clip` (colour frame s+1+step, the cloud `pointxyz{s+1+step}`) drawn
    /// as `config` says. Fails naming the file, the HDF5 path and the frame when the cloud is
    /// missing, empty, not finite, or its xyz and colour differ in length, and with `stored`
    /// when it does not hold exactly `config.points` points.
    pub fn sampled_pointcloud(
        &self,
        clip: &Clip,
        step: usize,
        config: &PointCloudConfig,
        seed: DrawSeed,
    ) -> Result<SampledCloud> {
        let frame = clip.start + 1 + step;
        if config.points == 0 {
            return Err(DataError::InvalidParameter {
                name: "pointcloud.points",
                value: "0".into(),
                expected: "at least one point per frame".into(),
            });
        }
        let cloud = self.pointcloud(&clip.scene, &clip.recording, frame)?;
        let bad = |path: String, problem: String, expected: String| DataError::BadValue {
            file: self.annotations_file().to_path_buf(),
            path,
            problem: format!("frame {frame}: {problem}"),
            expected,
        };
        let xyz_path = Layout::pointxyz_path(&clip.scene, &clip.recording, frame);
        if cloud.xyz.is_empty() {
            return Err(bad(
                xyz_path,
                "no points".into(),
                "at least one point".into(),
            ));
        }
        for (values, path) in [
            (&cloud.xyz, xyz_path.clone()),
            (
                &cloud.color,
                Layout::pointcolor_path(&clip.scene, &clip.recording, frame),
            ),
        ] {
            if let Some(row) = values.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
                return Err(bad(
                    path,
                    format!("point {row} is not finite"),
                    "finite values".into(),
                ));
            }
        }
        let stored = cloud.xyz.len();
        let chosen: Vec<usize> = match config.sampling {
            PointSampling::Stored if stored != config.points => {
                return Err(bad(
                    xyz_path,
                    format!(
                        "{stored} points stored, pointcloud.points = {}",
                        config.points
                    ),
                    "exactly pointcloud.points points with pointcloud.sampling = \"stored\"".into(),
                ));
            }
            PointSampling::Stored => (0..stored).collect(),
            PointSampling::Random => {
                let mut rng = seed.rng(step);
                (0..config.points)
                    .map(|_| rng.random_range(0..stored))
                    .collect()
            }
        };
        let rows = |values: &[[f64; 3]]| {
            chosen
                .iter()
                .flat_map(|&i| values[i].map(|v| v as f32))
                .collect()
        };
        Ok(SampledCloud {
            xyz: rows(&cloud.xyz),
            colour: rows(&cloud.color),
        })
    }
}
