//! Where a predictor's time goes, summed over the frames it predicted.

use std::time::Duration;

/// Time spent per stage, summed over `frames` frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// Frames predicted.
    pub frames: usize,
    /// Network steps run (one per batch).
    pub steps: usize,
    /// MediaPipe Hands.
    pub hands: Duration,
    /// Colour conversion, resizing and normalization.
    pub preprocess: Duration,
    /// The network step (backbone, MLPs, temporal model, x/y/z heads) and decoding, read back.
    pub network: Duration,
    /// Post-processing, projection and confidence.
    pub post: Duration,
}

impl Profile {
    /// Milliseconds per frame of a stage total.
    pub fn per_frame_ms(&self, total: Duration) -> f64 {
        total.as_secs_f64() * 1e3 / self.frames.max(1) as f64
    }

    /// Milliseconds per frame of every stage together.
    pub fn total_ms(&self) -> f64 {
        self.per_frame_ms(self.hands + self.preprocess + self.network + self.post)
    }
}
