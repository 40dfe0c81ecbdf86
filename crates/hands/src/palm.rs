//! PalmDetectionCpu: the letterboxed 192x192 input, the palm model, decoding, NMS, letterbox removal.

use std::path::Path;

use image::RgbImage;

use crate::anchors::{PALM_INPUT, palm_anchors};
use crate::detection::{Detection, decode, remove_letterbox, weighted_nms};
use crate::engine::{EngineOptions, Network, Workers};
use crate::error::HandsError;
use crate::warp::{Border, RotatedRect, crop_to_tensor, pad_to_square};

/// The palm-detection model with its pre- and post-processing.
pub struct PalmDetector {
    net: Network,
    anchors: Vec<[f32; 2]>,
}

impl PalmDetector {
    /// Loads `palm_detection_{lite,full}.tflite` for `engine`.
    pub fn load(
        path: &Path,
        engine: EngineOptions,
        workers: Workers,
    ) -> Result<PalmDetector, HandsError> {
        let anchors = palm_anchors();
        let input = [1, PALM_INPUT, PALM_INPUT, 3];
        let net = Network::load_on(
            path,
            "palm detection",
            input,
            &[anchors.len() * 18, anchors.len()],
            engine,
            workers,
        )?;
        Ok(PalmDetector { net, anchors })
    }

    /// Palms in `image` with score >= `min_score`, best first, normalized to the image.
    pub fn detect(
        &mut self,
        image: &RgbImage,
        min_score: f32,
    ) -> Result<Vec<Detection>, HandsError> {
        let (w, h) = (image.width() as f32, image.height() as f32);
        let mut roi = RotatedRect {
            center_x: 0.5 * w,
            center_y: 0.5 * h,
            width: w,
            height: h,
            rotation: 0.0,
        };
        let pad = pad_to_square(&mut roi);
        let Some(input) = crop_to_tensor(image, &roi, PALM_INPUT, Border::Zero) else {
            return Ok(Vec::new());
        };
        let out = self.net.run(input)?;
        let mut detections = weighted_nms(decode(&out[0], &out[1], &self.anchors, min_score));
        for d in &mut detections {
            remove_letterbox(d, pad);
        }
        Ok(detections)
    }
}
