//! HandLandmarkCpu: the rotated 224x224 crop, the landmark model and its post-processing.

use std::path::Path;

use image::RgbImage;

use crate::detected_hand::{Hand, Handedness};
use crate::engine::{EngineOptions, Network, Workers};
use crate::error::HandsError;
use crate::rect::NormRect;
use crate::warp::{Border, crop_to_tensor, pad_to_square};

/// Landmark model input size (square).
pub const LANDMARK_INPUT: usize = 224;
const NORMALIZE_Z: f32 = 0.4;

/// The hand-landmark model with its pre- and post-processing.
pub struct LandmarkModel {
    net: Network,
}

impl LandmarkModel {
    /// Loads `hand_landmark_{lite,full}.tflite` for `engine`.
    pub fn load(
        path: &Path,
        engine: EngineOptions,
        workers: Workers,
    ) -> Result<LandmarkModel, HandsError> {
        let input = [1, LANDMARK_INPUT, LANDMARK_INPUT, 3];
        Ok(LandmarkModel {
            net: Network::load_on(
                path,
                "hand landmark",
                input,
                &[63, 1, 1, 63],
                engine,
                workers,
            )?,
        })
    }

    /// Runs on `rect` of `image`; None when presence < `min_presence` or the ROI is degenerate.
    pub fn run(
        &mut self,
        image: &RgbImage,
        rect: &NormRect,
        min_presence: f32,
    ) -> Result<Option<Hand>, HandsError> {
        let size = (image.width(), image.height());
        let mut roi = rect.to_pixels(size);
        let pad = pad_to_square(&mut roi);
        let Some(input) = crop_to_tensor(image, &roi, LANDMARK_INPUT, Border::Replicate) else {
            return Ok(None);
        };
        let out = self.net.run(input)?;
        let (raw, presence, raw_handedness, world) = (&out[0], out[1][0], out[2][0], &out[3]);
        if presence < min_presence {
            return Ok(None);
        }
        let (lr, tb) = (pad[0] + pad[2], pad[1] + pad[3]);
        let (cos_r, sin_r) = (rect.rotation.cos(), rect.rotation.sin());
        let s = LANDMARK_INPUT as f32;
        let landmarks = std::array::from_fn(|i| {
            let (x, y, z) = (
                raw[3 * i] / s,
                raw[3 * i + 1] / s,
                raw[3 * i + 2] / s / NORMALIZE_Z,
            );
            let (x, y, z) = (
                (x - pad[0]) / (1.0 - lr),
                (y - pad[1]) / (1.0 - tb),
                z / (1.0 - lr),
            );
            let (dx, dy) = (x - 0.5, y - 0.5);
            [
                (cos_r * dx - sin_r * dy) * rect.width + rect.x_center,
                (sin_r * dx + cos_r * dy) * rect.height + rect.y_center,
                z * rect.width,
            ]
        });
        let world_landmarks = std::array::from_fn(|i| {
            let (x, y, z) = (world[3 * i], world[3 * i + 1], world[3 * i + 2]);
            [cos_r * x - sin_r * y, sin_r * x + cos_r * y, z]
        });
        // Binary classification: Left = raw, Right = 1 - raw; the larger is reported.
        let right = (1.0 - raw_handedness as f64) as f32;
        let (handedness, score) = if right > raw_handedness {
            (Handedness::Right, right)
        } else {
            (Handedness::Left, raw_handedness)
        };
        Ok(Some(Hand {
            landmarks,
            world_landmarks,
            handedness,
            score,
            presence,
            roi: Some(*rect),
        }))
    }
}
