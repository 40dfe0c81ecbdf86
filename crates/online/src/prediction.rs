//! What the predictor returns for one frame of one stream.

use egopat3d_data::HandLandmarks;
use egopat3d_data::Intrinsics;
use serde::Serialize;

/// The prediction of one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Prediction {
    /// Index (0-based) of the frame in the current action (since the stream's start or reset).
    pub frame: usize,
    /// The 3D action target in the current camera frame (metres; x right, y down, z forward),
    /// after post-processing.
    pub target: [f64; 3],
    /// The network's decoded target before post-processing.
    pub raw: [f64; 3],
    /// `target` projected with the configured intrinsics, normalized image (u, v); None when
    /// it is not in front of the camera.
    pub projection: Option<[f64; 2]>,
    /// The hand landmarks the network saw (None: no hand).
    pub hand: Option<HandLandmarks>,
    /// The 2D hand position (`hand.position_landmark`), normalized image (x, y).
    pub hand_position: Option<[f64; 2]>,
    /// How peaked the x, y, z heads are, in [0, 1] (see [`crate::confidence`]).
    pub confidence: f64,
    /// Frames missing between the previous frame of this stream and this one.
    pub dropped: u64,
}

/// A camera-frame point projected to normalized image (u, v) with `k`; None behind the camera.
pub fn project(k: &Intrinsics, p: [f64; 3]) -> Option<[f64; 2]> {
    k.project_normalized(p).filter(|_| p[2].is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_by_hand() {
        let k = Intrinsics::new(100.0, 100.0, 50.0, 40.0, 100, 80);
        // (100 * 0.2 / 2 + 50) / 100 = 0.6; (100 * 0.4 / 2 + 40) / 80 = 0.75.
        assert_eq!(project(&k, [0.2, 0.4, 2.0]), Some([0.6, 0.75]));
        assert_eq!(project(&k, [0.2, 0.4, -1.0]), None);
    }
}
