//! How hand landmarks become the network's input (the 42-number vector fed to the hand MLP) and
//! the 2D hand position of the hand loss and the post-processing: the feature keys of the
//! experiment's `[hand]` section.

use burn::prelude::*;
use egopat3d_data::types::HandLandmarks;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

/// Number of MediaPipe hand landmarks.
pub const LANDMARKS: usize = 21;
/// Length of the landmark vector fed to the hand MLP.
pub const LANDMARK_FEATURES: usize = 2 * LANDMARKS;

/// What the two numbers per landmark are (`hand.landmark_pairs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LandmarkPairs {
    /// (x, y) per landmark, as the paper describes.
    Xy,
    /// (x, x) per landmark: the reference's loader writes `lm.x` twice.
    Xx,
}

/// How landmarks become network input and hand-position targets (`hand.landmark_pairs`,
/// `hand.position_landmark`).
#[derive(Config, Debug)]
pub struct LandmarkFeatures {
    /// (x, y) or the reference's (x, x) per landmark (`hand.landmark_pairs`).
    #[config(default = "LandmarkPairs::Xy")]
    pub landmark_pairs: LandmarkPairs,
    /// Which landmark is "the hand position" of the hand loss and the post-processing
    /// (`hand.position_landmark`; the reference uses 5, the index-finger MCP; the paper says 8).
    #[config(default = 5)]
    pub position_landmark: usize,
}

impl LandmarkFeatures {
    /// Checks that the position landmark is one of the 21.
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.position_landmark >= LANDMARKS {
            return Err(ModelError::Config {
                key: "hand.position_landmark",
                reason: format!(
                    "need a landmark index 0..{LANDMARKS}, got {}",
                    self.position_landmark
                ),
            });
        }
        Ok(())
    }

    /// The 42 numbers for one frame; all zeros when no hand was detected.
    pub fn features(&self, hand: Option<&HandLandmarks>) -> [f32; LANDMARK_FEATURES] {
        let mut out = [0.0; LANDMARK_FEATURES];
        if let Some(hand) = hand {
            for (pair, [x, y]) in out.chunks_exact_mut(2).zip(hand.xy) {
                pair[0] = x;
                pair[1] = match self.landmark_pairs {
                    LandmarkPairs::Xy => y,
                    LandmarkPairs::Xx => x,
                };
            }
        }
        out
    }

    /// The 2D hand position (normalized image x, y) for one frame; (0, 0) when no hand was detected.
    pub fn position(&self, hand: Option<&HandLandmarks>) -> [f32; 2] {
        hand.and_then(|h| h.xy.get(self.position_landmark).copied())
            .unwrap_or([0.0, 0.0])
    }

    /// Landmark vectors of a padded batch of clips as a tensor [B, T, 42] (missing frames are zeros).
    pub fn features_tensor(
        &self,
        clips: &[Vec<Option<HandLandmarks>>],
        padded: usize,
        device: &Device,
    ) -> Tensor<3> {
        let mut data = vec![0.0f32; clips.len() * padded * LANDMARK_FEATURES];
        for (b, clip) in clips.iter().enumerate() {
            for (t, hand) in clip.iter().take(padded).enumerate() {
                let start = (b * padded + t) * LANDMARK_FEATURES;
                data[start..start + LANDMARK_FEATURES]
                    .copy_from_slice(&self.features(hand.as_ref()));
            }
        }
        Tensor::from_data(
            TensorData::new(data, [clips.len(), padded, LANDMARK_FEATURES]),
            device,
        )
    }
}

/// The reference's "hand seen" test: both coordinates of the hand position are non-zero.
pub fn hand_seen(position: [f64; 2]) -> bool {
    position[0] != 0.0 && position[1] != 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn landmarks() -> HandLandmarks {
        let mut xy = [[0.0; 2]; LANDMARKS];
        for (i, p) in xy.iter_mut().enumerate() {
            *p = [i as f32 / 64.0, 0.5 + i as f32 / 64.0]; // exact in f32
        }
        HandLandmarks {
            xy,
            world: [[0.0; 3]; LANDMARKS],
            right: true,
            score: 0.9,
        }
    }

    #[test]
    fn landmark_vector_is_xy_or_the_reference_xx() {
        let hand = landmarks();
        let xy = LandmarkFeatures::new().features(Some(&hand));
        assert_eq!((xy[10], xy[11]), (5.0 / 64.0, 0.5 + 5.0 / 64.0));
        let xx = LandmarkFeatures::new()
            .with_landmark_pairs(LandmarkPairs::Xx)
            .features(Some(&hand));
        assert_eq!((xx[10], xx[11]), (5.0 / 64.0, 5.0 / 64.0));
        assert_eq!(
            LandmarkFeatures::new().features(None),
            [0.0; LANDMARK_FEATURES]
        );
    }

    #[test]
    fn hand_position_is_the_configured_landmark() {
        let hand = landmarks();
        assert_eq!(
            LandmarkFeatures::new().position(Some(&hand)),
            [5.0 / 64.0, 0.5 + 5.0 / 64.0]
        );
        assert_eq!(
            LandmarkFeatures::new()
                .with_position_landmark(8)
                .position(Some(&hand)),
            [8.0 / 64.0, 0.5 + 8.0 / 64.0]
        );
        assert_eq!(LandmarkFeatures::new().position(None), [0.0, 0.0]);
        assert!(
            LandmarkFeatures::new()
                .with_position_landmark(21)
                .validate()
                .is_err()
        );
        assert!(hand_seen([0.1, 0.2]) && !hand_seen([0.1, 0.0]) && !hand_seen([0.0, 0.2]));
    }

    #[test]
    fn features_tensor_pads_with_zeros() {
        let hand = landmarks();
        let t =
            LandmarkFeatures::new().features_tensor(&[vec![Some(hand), None]], 3, &Device::flex());
        assert_eq!(t.dims(), [1, 3, LANDMARK_FEATURES]);
        let v = t.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(v[11], 0.5 + 5.0 / 64.0);
        assert!(v[LANDMARK_FEATURES..].iter().all(|x| *x == 0.0));
    }
}
