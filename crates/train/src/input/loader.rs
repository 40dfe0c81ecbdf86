//! Loads one clip's inputs: frames from the frame cache, landmarks from the landmark cache,
//! per-frame ground truth from the odometry.

use std::collections::HashMap;
use std::sync::Arc;

use egopat3d_data::{Cache, Clip, Dataset, HandLandmarks, RecordingLandmarks};
use egopat3d_model::hand::{LANDMARK_FEATURES, LandmarkFeatures};

use crate::error::{Result, TrainError};
use egopat3d_runtime::config::{ExperimentConfig, Normalize};
use egopat3d_runtime::pixels::append_chw;

/// One clip, ready to batch: T frames of pixels, landmark features, hand positions and targets.
#[derive(Debug, Clone, Default)]
pub struct ClipSample {
    /// Number of frames T.
    pub len: usize,
    /// T frames of 3 x size x size floats, channel-first.
    pub pixels: Vec<f32>,
    /// T landmark vectors of 42 numbers (zeros where no hand).
    pub landmarks: Vec<[f32; LANDMARK_FEATURES]>,
    /// T 2D hand positions (zeros where no hand).
    pub hand: Vec<[f32; 2]>,
    /// T depths of the hand's own, with `post.depth = "hand"` (else, or where no hand or no
    /// world landmarks, None).
    pub hand_depth: Vec<Option<f64>>,
    /// T target points in each frame's camera, metres.
    pub target: Vec<[f64; 3]>,
}

/// Reads clips of one dataset through the caches, as the config says.
pub struct ClipLoader<'a> {
    dataset: &'a Dataset,
    cache: &'a Cache,
    size: usize,
    normalize: Normalize,
    hand: LandmarkFeatures,
    params: Option<String>,
    recordings: HashMap<(String, String), Arc<RecordingLandmarks>>,
    post: egopat3d_model::post::PostConfig,
}

impl<'a> ClipLoader<'a> {
    /// A loader for `config`'s input size, normalization and landmark source.
    pub fn new(dataset: &'a Dataset, cache: &'a Cache, config: &ExperimentConfig) -> Self {
        Self {
            dataset,
            cache,
            size: config.input.size,
            normalize: config.input.normalize,
            hand: egopat3d_runtime::model_config::landmark_features(config),
            params: config.hand.cache_params(),
            recordings: HashMap::new(),
            post: egopat3d_runtime::model_config::post_config(config),
        }
    }

    /// The configured input size.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Loads every input of `clip`.
    pub fn load(&mut self, clip: &Clip) -> Result<ClipSample> {
        let target = self.dataset.ground_truth(clip)?;
        if target.len() != clip.len() {
            return Err(TrainError::GroundTruthLength {
                scene: clip.scene.clone(),
                recording: clip.recording.clone(),
                row: clip.row,
                got: target.len(),
                expected: clip.len(),
            });
        }
        let hands = self.clip_landmarks(clip)?;
        let plane = 3 * self.size * self.size;
        let mut pixels = Vec::with_capacity(clip.len() * plane);
        for frame in clip.frames() {
            let rgb = self.cache.frame(
                self.dataset,
                &clip.scene,
                &clip.recording,
                frame,
                self.size as u32,
            )?;
            if rgb.len() != plane {
                return Err(TrainError::FrameSize {
                    scene: clip.scene.clone(),
                    recording: clip.recording.clone(),
                    frame,
                    got: rgb.len(),
                    expected: plane,
                    size: self.size,
                });
            }
            append_chw(&rgb, self.size, self.normalize, &mut pixels);
        }
        Ok(ClipSample {
            len: clip.len(),
            pixels,
            landmarks: hands
                .iter()
                .map(|h| self.hand.features(h.as_ref()))
                .collect(),
            hand: hands
                .iter()
                .map(|h| self.hand.position(h.as_ref()))
                .collect(),
            hand_depth: hands
                .iter()
                .map(|h| {
                    self.post
                        .hand_depth(h.as_ref(), self.hand.position_landmark)
                })
                .collect(),
            target,
        })
    }

    /// The landmarks of each frame of `clip` (None: no hand; all None without a landmark source).
    fn clip_landmarks(&mut self, clip: &Clip) -> Result<Vec<Option<HandLandmarks>>> {
        let Some(params) = &self.params else {
            return Ok(vec![None; clip.len()]);
        };
        let key = (clip.scene.clone(), clip.recording.clone());
        let recording = match self.recordings.get(&key) {
            Some(r) => r.clone(),
            None => {
                let entry = self
                    .cache
                    .landmarks(self.dataset.source(), &clip.scene, &clip.recording, params)?
                    .ok_or_else(|| TrainError::MissingLandmarks {
                        scene: clip.scene.clone(),
                        recording: clip.recording.clone(),
                        params: params.clone(),
                    })?;
                let entry = Arc::new(entry);
                self.recordings.insert(key, entry.clone());
                entry
            }
        };
        Ok(clip
            .frames()
            .map(|f| recording.frames.get(&f).cloned().flatten())
            .collect())
    }
}
