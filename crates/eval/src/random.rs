//! The Random baseline of Table I: per frame, a uniform point in the [min, max] box of the
//! training split's per-frame ground-truth labels, seeded, written as a result folder.

use std::path::Path;

use egopat3d_data::clips::TRAIN_SPLIT;
use egopat3d_data::{Clip, Dataset};
use rand::SeedableRng;
use rand::distr::{Distribution, Uniform};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result, io};
use crate::result_folder::{list_clips, write_clip_result};
use egopat3d_data::progress::bar as progress_bar;

/// What the baselines need from a dataset: its clips and their per-frame ground truth.
pub trait ClipSource {
    /// The clips of `split`, as its loader yields them.
    fn split_clips(&self, split: &str) -> Result<Vec<Clip>>;
    /// Per-frame ground truth P_i^gt of `clip`, metres, one row per frame.
    fn clip_ground_truth(&self, clip: &Clip) -> Result<Vec<[f64; 3]>>;
}

/// A released (or synthetic) dataset read through the data crate's loaders.
impl ClipSource for Dataset {
    fn split_clips(&self, split: &str) -> Result<Vec<Clip>> {
        let index = self.clips(split)?;
        if !index.skipped.is_empty() {
            tracing::info!(
                "{split}: {} clips not yielded by the loader (see `egopat3d data inspect`)",
                index.skipped.len()
            );
        }
        Ok(index.clips)
    }

    fn clip_ground_truth(&self, clip: &Clip) -> Result<Vec<[f64; 3]>> {
        Ok(self.ground_truth(clip)?)
    }
}

/// An axis-aligned box of label points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LabelBox {
    /// Smallest x, y, z of the labels.
    pub min: [f64; 3],
    /// Largest x, y, z of the labels.
    pub max: [f64; 3],
}

impl LabelBox {
    /// The box of `points`; `None` when there are none.
    pub fn of_points<'a>(points: impl IntoIterator<Item = &'a [f64; 3]>) -> Option<Self> {
        let mut bbox: Option<LabelBox> = None;
        for p in points {
            match &mut bbox {
                Some(b) => b.include(p),
                None => bbox = Some(LabelBox { min: *p, max: *p }),
            }
        }
        bbox
    }

    /// The box of the per-frame ground truth of every clip of `split`; a non-finite label is an error.
    pub fn of_split(source: &impl ClipSource, split: &str) -> Result<Self> {
        let clips = source.split_clips(split)?;
        let bar = progress_bar(clips.len() as u64, "label box", "clips");
        let mut bbox: Option<LabelBox> = None;
        for clip in &clips {
            let gt = source.clip_ground_truth(clip)?;
            if let Some(i) = gt.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
                return Err(EvalError::BadClip {
                    what: format!(
                        "{}/{}/{}-{}",
                        clip.scene, clip.recording, clip.start, clip.end
                    ),
                    message: format!("ground truth row {} is not finite", i + 1),
                });
            }
            for p in &gt {
                match &mut bbox {
                    Some(b) => b.include(p),
                    None => bbox = LabelBox::of_points([p]),
                }
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        bbox.ok_or_else(|| EvalError::NoLabels {
            split: split.to_string(),
        })
    }

    fn include(&mut self, p: &[f64; 3]) {
        for ((lo, hi), v) in self.min.iter_mut().zip(&mut self.max).zip(p) {
            *lo = lo.min(*v);
            *hi = hi.max(*v);
        }
    }
}

/// The seeded sampler: each call draws one independent uniform point per frame.
pub struct RandomBaseline {
    axes: [Uniform<f64>; 3],
    rng: ChaCha8Rng,
}

impl RandomBaseline {
    /// A sampler over `bbox` seeded with `seed` (ChaCha8).
    pub fn new(bbox: LabelBox, seed: u64) -> Result<Self> {
        let axis = |k: usize| {
            Uniform::new_inclusive(bbox.min[k], bbox.max[k]).map_err(|e| EvalError::BadClip {
                what: "Random baseline box".to_string(),
                message: format!("axis {k}: [{}, {}]: {e}", bbox.min[k], bbox.max[k]),
            })
        };
        Ok(Self {
            axes: [axis(0)?, axis(1)?, axis(2)?],
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// One point per frame for a clip of `frames` frames.
    pub fn predict(&mut self, frames: usize) -> Vec<[f64; 3]> {
        (0..frames)
            .map(|_| std::array::from_fn(|k| self.axes[k].sample(&mut self.rng)))
            .collect()
    }
}

/// What a Random baseline run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RandomRun {
    /// The box of the training labels the points were drawn from.
    pub bbox: LabelBox,
    /// Clips written.
    pub clips: usize,
}

/// Runs the Random baseline on every clip of `split` into the result folder `dir`. A folder
/// that already holds clip results is refused unless `overwrite`, which first removes those
/// clip files (and nothing else).
pub fn run_random_baseline(
    source: &impl ClipSource,
    split: &str,
    seed: u64,
    dir: &Path,
    overwrite: bool,
) -> Result<RandomRun> {
    clear_results(dir, overwrite)?;
    let bbox = LabelBox::of_split(source, TRAIN_SPLIT)?;
    tracing::info!(
        "Random baseline box of {TRAIN_SPLIT} labels: min {:?}, max {:?}",
        bbox.min,
        bbox.max
    );
    let mut baseline = RandomBaseline::new(bbox, seed)?;
    let clips = source.split_clips(split)?;
    let bar = progress_bar(clips.len() as u64, "Random baseline", "clips");
    for clip in &clips {
        let gt = source.clip_ground_truth(clip)?;
        let preds = baseline.predict(gt.len());
        write_clip_result(
            dir,
            &clip.scene,
            &clip.recording,
            clip.start,
            clip.end,
            &preds,
            &gt,
        )?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(RandomRun {
        bbox,
        clips: clips.len(),
    })
}

/// Refuses (or with `overwrite` removes) the clip files already in `dir`.
fn clear_results(dir: &Path, overwrite: bool) -> Result<()> {
    if !dir.is_dir() {
        return Ok(());
    }
    let existing = match list_clips(dir) {
        Ok(clips) => clips,
        Err(EvalError::NoResults { .. }) => return Ok(()),
        Err(EvalError::MissingGroundTruth { pred, .. }) if !overwrite => {
            return Err(EvalError::NotEmpty {
                path: dir.to_path_buf(),
                example: pred,
            });
        }
        Err(e) => return Err(e),
    };
    if !overwrite {
        return Err(EvalError::NotEmpty {
            path: dir.to_path_buf(),
            example: existing[0].pred.clone(),
        });
    }
    for clip in &existing {
        for file in [&clip.pred, &clip.gt] {
            std::fs::remove_file(file).map_err(io(file))?;
        }
    }
    Ok(())
}
