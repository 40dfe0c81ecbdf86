//! One detected hand as mp.solutions.hands reports it, and its conversions.

use serde::{Deserialize, Serialize};

use crate::rect::NormRect;

/// Handedness in MediaPipe's convention (it assumes a mirrored, selfie image).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Handedness {
    Left,
    Right,
}

/// A hand: 21 landmarks (x, y normalized to the image, z scaled like x), world landmarks in metres,
/// handedness with its score, presence score and the ROI the landmarks came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hand {
    pub landmarks: [[f32; 3]; 21],
    pub world_landmarks: [[f32; 3]; 21],
    pub handedness: Handedness,
    /// The handedness classification score MediaPipe reports.
    pub score: f32,
    /// The hand-presence score (thresholded by min_tracking_confidence).
    pub presence: f32,
    /// The crop the landmark model saw.
    #[serde(skip)]
    pub roi: Option<NormRect>,
}

/// The `--json` document: `{"hands": [...]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandsJson {
    pub hands: Vec<HandJson>,
}

/// One entry of [`HandsJson`], the fields mp.solutions.hands gives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandJson {
    pub landmarks: Vec<[f32; 3]>,
    pub world_landmarks: Vec<[f32; 3]>,
    pub handedness: Handedness,
    pub score: f32,
}

impl HandsJson {
    /// The hands of one image.
    pub fn new(hands: &[Hand]) -> HandsJson {
        HandsJson {
            hands: hands
                .iter()
                .map(|h| HandJson {
                    landmarks: h.landmarks.to_vec(),
                    world_landmarks: h.world_landmarks.to_vec(),
                    handedness: h.handedness,
                    score: h.score,
                })
                .collect(),
        }
    }
}

impl From<&Hand> for egopat3d_data::HandLandmarks {
    fn from(h: &Hand) -> Self {
        egopat3d_data::HandLandmarks {
            xy: h.landmarks.map(|[x, y, _]| [x, y]),
            world: h.world_landmarks,
            right: h.handedness == Handedness::Right,
            score: h.score,
        }
    }
}
