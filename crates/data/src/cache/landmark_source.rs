//! What computed a recording's landmarks, which names its landmark cache entry (the `params`
//! of [`super::Cache::put_landmarks`] and [`super::Cache::landmarks`]).

use std::fmt;

use serde::{Deserialize, Serialize};

/// Entry name of a synthetic set's ground-truth landmarks (its `landmarks.hdf5` sidecar).
pub const SYNTHETIC_GROUND_TRUTH: &str = "synthetic-gt";

/// Which MediaPipe hand-landmark model ran (mp.solutions.hands' `model_complexity`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Complexity {
    /// `*_lite.tflite` (model_complexity = 0).
    Lite,
    /// `*_full.tflite` (model_complexity = 1).
    Full,
}

impl Complexity {
    /// From mp.solutions.hands' integer option; None for anything but 0 and 1.
    pub fn from_model_complexity(c: u8) -> Option<Complexity> {
        match c {
            0 => Some(Complexity::Lite),
            1 => Some(Complexity::Full),
            _ => None,
        }
    }

    /// "lite" or "full", as in the model file names.
    pub fn name(self) -> &'static str {
        match self {
            Complexity::Lite => "lite",
            Complexity::Full => "full",
        }
    }
}

/// The landmark source of a cache entry; its `Display` is the entry's name.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LandmarkSource {
    /// The synthetic set's ground truth: `synthetic-gt`.
    SyntheticGroundTruth,
    /// MediaPipe Hands with these options:
    /// `mediapipe:{lite|full}:{static|track}:{min_detection}:{min_tracking}`, with
    /// `:hands{n}` appended when `max_num_hands` is not 1 (the method reads one hand).
    MediaPipe {
        /// The landmark model.
        complexity: Complexity,
        /// A fresh palm detection on every frame instead of tracking.
        static_image_mode: bool,
        /// `min_detection_confidence`.
        min_detection_confidence: f32,
        /// `min_tracking_confidence`.
        min_tracking_confidence: f32,
        /// `max_num_hands`.
        max_num_hands: usize,
    },
}

impl LandmarkSource {
    /// The one-hand MediaPipe pass the trainer reads: the full model, confidences 0.5 (mp's
    /// defaults), tracking unless `static_image_mode`.
    pub fn mediapipe_default(static_image_mode: bool) -> LandmarkSource {
        LandmarkSource::MediaPipe {
            complexity: Complexity::Full,
            static_image_mode,
            min_detection_confidence: 0.5,
            min_tracking_confidence: 0.5,
            max_num_hands: 1,
        }
    }

    /// The cache entry name (`params`) of this source.
    pub fn entry_name(&self) -> String {
        self.to_string()
    }
}

impl fmt::Display for LandmarkSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            LandmarkSource::SyntheticGroundTruth => f.write_str(SYNTHETIC_GROUND_TRUTH),
            LandmarkSource::MediaPipe {
                complexity,
                static_image_mode,
                min_detection_confidence,
                min_tracking_confidence,
                max_num_hands,
            } => {
                let mode = if static_image_mode { "static" } else { "track" };
                write!(
                    f,
                    "mediapipe:{}:{mode}:{min_detection_confidence}:{min_tracking_confidence}",
                    complexity.name()
                )?;
                if max_num_hands != 1 {
                    write!(f, ":hands{max_num_hands}")?;
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entry_names_are_what_hands_and_train_wrote() {
        assert_eq!(
            LandmarkSource::SyntheticGroundTruth.entry_name(),
            "synthetic-gt"
        );
        assert_eq!(
            LandmarkSource::mediapipe_default(false).entry_name(),
            "mediapipe:full:track:0.5:0.5"
        );
        assert_eq!(
            LandmarkSource::mediapipe_default(true).entry_name(),
            "mediapipe:full:static:0.5:0.5"
        );
        let two_lite = LandmarkSource::MediaPipe {
            complexity: Complexity::Lite,
            static_image_mode: false,
            min_detection_confidence: 0.25,
            min_tracking_confidence: 0.75,
            max_num_hands: 2,
        };
        assert_eq!(
            two_lite.entry_name(),
            "mediapipe:lite:track:0.25:0.75:hands2"
        );
        assert_eq!(Complexity::from_model_complexity(0), Some(Complexity::Lite));
        assert_eq!(Complexity::from_model_complexity(2), None);
    }
}
