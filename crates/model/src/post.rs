//! Post-processing (config section `[post]`): pull the projected prediction towards the hand
//! when the hand moves little compared with its largest move so far, then back-project at the
//! predicted depth (or, with `post.depth = "hand"`, at the predicted depth pulled towards the
//! hand's own metric depth by the same weight).

use burn::prelude::*;
use serde::{Deserialize, Serialize};

pub use egopat3d_data::Intrinsics;

use crate::error::ModelError;
use crate::hand::hand_seen;
use egopat3d_data::types::HandLandmarks;

/// How far the hand moved between two frames (`post.distance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Distance {
    /// dx^2 + dy^2, what the reference computes.
    Squared,
    /// sqrt(dx^2 + dy^2), what the paper writes.
    L2,
}

/// Where the back-projection's depth comes from (`post.depth`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthSource {
    /// The network's predicted depth, as the paper does.
    #[default]
    Network,
    /// The network's depth blended towards the hand's own depth
    /// ([`crate::hand_depth::landmark_depth`] of the position landmark) by the weight that
    /// blends (u, v) towards the hand: new here, not the paper's.
    Hand,
}

/// Config section `[post]`.
#[derive(Config, Debug)]
pub struct PostConfig {
    /// Whether predictions are post-processed at all (`post.enabled`).
    #[config(default = true)]
    pub enabled: bool,
    /// Hand displacement measure (`post.distance`).
    #[config(default = "Distance::Squared")]
    pub distance: Distance,
    /// Frames (0-based index) before which no blending happens (`post.warmup`).
    #[config(default = 10)]
    pub warmup: usize,
    /// Reference mode: truncate the projection to integer pixels and clamp it as the reference
    /// does, including its typo that writes the clamped v into u (`post.integer_pixels`).
    #[config(default = false)]
    pub integer_pixels: bool,
    /// Camera intrinsics (`post.intrinsics.*`).
    #[config(default = "Intrinsics::KINECT_4K")]
    pub intrinsics: Intrinsics,
    /// Where the depth comes from (`post.depth`).
    #[config(default = "DepthSource::Network")]
    pub depth: DepthSource,
}

impl PostConfig {
    /// Checks the intrinsics are finite and positive where they must be.
    pub fn validate(&self) -> Result<(), ModelError> {
        self.intrinsics.validate().map_err(|e| ModelError::Config {
            key: match e.field {
                "fx" => "post.intrinsics.fx",
                "fy" => "post.intrinsics.fy",
                "cx" => "post.intrinsics.cx",
                "cy" => "post.intrinsics.cy",
                "width" => "post.intrinsics.width",
                _ => "post.intrinsics.height",
            },
            reason: e.to_string(),
        })
    }

    /// The hand's own depth at landmark `landmark` when post-processing reads it
    /// (`post.depth = "hand"`); None otherwise, or without a hand or its world landmarks.
    pub fn hand_depth(&self, hand: Option<&HandLandmarks>, landmark: usize) -> Option<f64> {
        if !self.enabled || self.depth != DepthSource::Hand {
            return None;
        }
        crate::hand_depth::landmark_depth(&self.intrinsics, hand?, landmark)
    }

    /// Post-processes a whole clip: `points[t]` predicted, `hands[t]` the hand position
    /// ((0, 0) or any zero coordinate when not seen), `depths[t]` the hand's own depth (used
    /// with `post.depth = "hand"`; missing entries are None).
    pub fn apply(
        &self,
        points: &[[f64; 3]],
        hands: &[[f64; 2]],
        depths: &[Option<f64>],
    ) -> Vec<[f64; 3]> {
        let mut post = PostProcessor::new(self.clone());
        points
            .iter()
            .zip(hands)
            .enumerate()
            .map(|(t, (&p, &h))| post.step(p, h, depths.get(t).copied().flatten()))
            .collect()
    }
}

/// Streaming post-processing: holds the previous hand position and the running maximum.
#[derive(Debug, Clone)]
pub struct PostProcessor {
    config: PostConfig,
    frame: usize,
    previous_hand: Option<[f64; 2]>,
    running_max: f64,
}

impl PostProcessor {
    /// A processor at the first frame of a clip.
    pub fn new(config: PostConfig) -> Self {
        Self {
            config,
            frame: 0,
            previous_hand: None,
            running_max: 0.0,
        }
    }

    /// The final point for the next frame from its prediction `p`, hand position `hand` and the
    /// hand's own depth `hand_depth` (read with `post.depth = "hand"`).
    pub fn step(&mut self, p: [f64; 3], hand: [f64; 2], hand_depth: Option<f64>) -> [f64; 3] {
        let frame = self.frame;
        self.frame += 1;
        if !self.config.enabled {
            return p;
        }
        let k = self.config.intrinsics;
        let [x, y, mut z] = p;
        let [w, h] = k.size();
        let mut u = (k.fx * x / z + k.cx) / w;
        let mut v = (k.fy * y / z + k.cy) / h;
        let seen = hand_seen(hand);
        if let (true, Some(previous)) = (seen, self.previous_hand) {
            let d = self.distance(hand, previous);
            self.running_max = self.running_max.max(d);
            // A hand that has never moved gives 0 / 0; keep the network's point then.
            if frame >= self.config.warmup && self.running_max > 0.0 {
                let r = d / self.running_max;
                u = r * u + (1.0 - r) * hand[0];
                v = r * v + (1.0 - r) * hand[1];
                if let (DepthSource::Hand, Some(zh)) = (self.config.depth, hand_depth) {
                    z = r * z + (1.0 - r) * zh;
                }
            }
        }
        self.previous_hand = seen.then_some(hand);
        let (u_px, v_px) = self.pixels(u, v);
        [(u_px - k.cx) * z / k.fx, (v_px - k.cy) * z / k.fy, z]
    }

    fn distance(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        let squared = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
        match self.config.distance {
            Distance::Squared => squared,
            Distance::L2 => squared.sqrt(),
        }
    }

    /// Normalized (u, v) -> pixel coordinates clamped to the image.
    fn pixels(&self, u: f64, v: f64) -> (f64, f64) {
        let [width, height] = self.config.intrinsics.size();
        let (u, v) = (u * width, v * height);
        if !self.config.integer_pixels {
            return (u.clamp(0.0, width), v.clamp(0.0, height));
        }
        // test_DDP.py: u = int(u * 3840); v = int(v * 2160); if u >= 3840: u = 3840; if u < 0: u = 0;
        // if v >= 2160: u = 2160 (sic); if v < 0: v = 0.
        let (mut u, mut v) = (u.trunc(), v.trunc());
        if u >= width {
            u = width;
        }
        if u < 0.0 {
            u = 0.0;
        }
        if v >= height {
            u = height;
        }
        if v < 0.0 {
            v = 0.0;
        }
        (u, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Round numbers: fx = fy = 100, principal point (50, 40), a 100 x 80 image, warm-up 2.
    fn config() -> PostConfig {
        PostConfig::new()
            .with_warmup(2)
            .with_intrinsics(Intrinsics::new(100.0, 100.0, 50.0, 40.0, 100, 80))
    }

    const POINT: [f64; 3] = [0.2, 0.4, 2.0]; // projects to (u, v) = (0.6, 0.75)

    /// Frames: 0 first hand; 1 moves 0.1 (before warm-up); 2 moves 0.05 (blend); 3 no hand;
    /// 4 hand again but none before; 5 moves 0.1 (= the max, r = 1); 6 off-image point, no hand.
    fn sequence() -> (Vec<[f64; 3]>, Vec<[f64; 2]>) {
        let points = vec![
            [0.0, 0.0, 2.0],
            POINT,
            POINT,
            POINT,
            POINT,
            POINT,
            [1.5, 0.0, 2.0],
        ];
        let hands = vec![
            [0.5, 0.5],
            [0.6, 0.5],
            [0.65, 0.5],
            [0.0, 0.0],
            [0.7, 0.5],
            [0.7, 0.6],
            [0.0, 0.3],
        ];
        (points, hands)
    }

    fn assert_close(got: &[[f64; 3]], want: &[[f64; 3]]) {
        assert_eq!(got.len(), want.len());
        for (t, (g, w)) in got.iter().zip(want).enumerate() {
            for i in 0..3 {
                assert!((g[i] - w[i]).abs() < 1e-9, "frame {t}: {g:?} vs {w:?}");
            }
        }
    }

    #[test]
    fn squared_distance_blends_after_warm_up() {
        let (points, hands) = sequence();
        // Frame 2: d = 0.05^2, m = 0.1^2, r = 0.25: u = 0.25 * 0.6 + 0.75 * 0.65 = 0.6375,
        // v = 0.25 * 0.75 + 0.75 * 0.5 = 0.5625 -> pixels (63.75, 45) -> x = 13.75 * 2 / 100, y = 5 * 2 / 100.
        // Frame 6: u = 1.25 -> clamped to the image edge 100 px -> x = 50 * 2 / 100.
        let want = [
            [0.0, 0.0, 2.0],
            POINT,
            [0.275, 0.1, 2.0],
            POINT,
            POINT,
            POINT,
            [1.0, 0.0, 2.0],
        ];
        assert_close(&config().apply(&points, &hands, &[]), &want);
    }

    #[test]
    fn hand_depth_is_blended_by_the_same_weight() {
        let (points, hands) = sequence();
        let depths = vec![Some(1.0); points.len()];
        // Frame 2: r = 0.25, z = 0.25 * 2 + 0.75 * 1 = 1.25 at pixels (63.75, 45).
        let mut want = [
            [0.0, 0.0, 2.0],
            POINT,
            [13.75 * 1.25 / 100.0, 5.0 * 1.25 / 100.0, 1.25],
            POINT,
            POINT,
            POINT,
            [1.0, 0.0, 2.0],
        ];
        let hand = config().with_depth(DepthSource::Hand);
        assert_close(&hand.apply(&points, &hands, &depths), &want);
        // without the hand's depth at that frame, or with the network's, the paper's point
        let mut missing = depths.clone();
        missing[2] = None;
        want[2] = [0.275, 0.1, 2.0];
        assert_close(&hand.apply(&points, &hands, &missing), &want);
        assert_close(&config().apply(&points, &hands, &depths), &want);
    }

    #[test]
    fn l2_distance_as_the_paper_writes() {
        let (points, hands) = sequence();
        // Frame 2: r = 0.05 / 0.1 = 0.5: u = 0.3 + 0.325 = 0.625, v = 0.375 + 0.25 = 0.625
        // -> pixels (62.5, 50) -> (0.25, 0.2).
        let want = [
            [0.0, 0.0, 2.0],
            POINT,
            [0.25, 0.2, 2.0],
            POINT,
            POINT,
            POINT,
            [1.0, 0.0, 2.0],
        ];
        assert_close(
            &config()
                .with_distance(Distance::L2)
                .apply(&points, &hands, &[]),
            &want,
        );
    }

    #[test]
    fn integer_pixels_reproduces_the_reference_truncation_and_clamp_typo() {
        let (mut points, mut hands) = sequence();
        // Frame 7: v = (50 + 40) / 80 = 1.125 -> 90 px >= 80: the reference writes 80 into u.
        points.push([0.0, 0.5, 1.0]);
        hands.push([0.0, 0.0]);
        let got = config()
            .with_integer_pixels(true)
            .apply(&points, &hands, &[]);
        // Frame 1: (60, 60) px exactly -> unchanged. Frame 2: (63.75, 45) -> (63, 45) -> x = 0.26.
        // Frame 7: u = 80 (typo), v = 90 -> x = 30 / 100, y = 50 / 100.
        let want = [
            [0.0, 0.0, 2.0],
            POINT,
            [0.26, 0.1, 2.0],
            POINT,
            POINT,
            POINT,
            [1.0, 0.0, 2.0],
            [0.3, 0.5, 1.0],
        ];
        assert_close(&got, &want);
        // Without the reference mode v is clamped to 80 px and u stays 50 px.
        let fixed = config().apply(&points, &hands, &[]);
        assert_close(&fixed[7..], &[[0.0, 0.4, 1.0]]);
    }

    #[test]
    fn streaming_equals_the_sequence_and_disabled_is_identity() {
        let (points, hands) = sequence();
        let mut post = PostProcessor::new(config());
        let streamed: Vec<_> = points
            .iter()
            .zip(&hands)
            .map(|(&p, &h)| post.step(p, h, None))
            .collect();
        assert_close(&streamed, &config().apply(&points, &hands, &[]));
        assert_close(
            &config().with_enabled(false).apply(&points, &hands, &[]),
            &points,
        );
    }

    #[test]
    fn reference_intrinsics_are_the_default_and_bad_ones_are_errors() {
        let k = PostConfig::new().intrinsics;
        assert_eq!(
            (k.fx, k.fy, k.cx, k.cy, k.width, k.height),
            (1808.20276, 1807.94556, 1942.28662, 1123.82178, 3840, 2160)
        );
        assert!(PostConfig::new().validate().is_ok());
        let bad = PostConfig::new().with_intrinsics(Intrinsics {
            fx: 0.0,
            ..Intrinsics::KINECT_4K
        });
        assert!(matches!(
            bad.validate(),
            Err(ModelError::Config {
                key: "post.intrinsics.fx",
                ..
            })
        ));
    }
}
