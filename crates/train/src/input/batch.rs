//! Collates clips into one padded batch: frames [B, T, 3, S, S], landmarks [B, T, 42] and the
//! loss targets, with each clip's real length so the loss counts only real frames.

use burn::prelude::*;
use egopat3d_model::hand::LANDMARK_FEATURES;
use egopat3d_model::loss::ClipTargets;

use super::loader::ClipSample;

/// A padded batch on a device.
#[derive(Debug, Clone)]
pub struct ClipBatch {
    /// Pixels [B, T, 3, S, S] (zeros on padding).
    pub frames: Tensor<5>,
    /// Landmark features [B, T, 42] (zeros on padding).
    pub landmarks: Tensor<3>,
    /// Targets and lengths for the loss.
    pub targets: ClipTargets,
}

/// Pads `samples` to `padded` frames (at least the longest sample) and puts them on `device`.
pub fn collate(samples: &[&ClipSample], padded: usize, size: usize, device: &Device) -> ClipBatch {
    let padded = samples.iter().map(|s| s.len).max().unwrap_or(1).max(padded);
    let b = samples.len();
    let plane = 3 * size * size;
    let mut pixels = vec![0.0f32; b * padded * plane];
    let mut landmarks = vec![0.0f32; b * padded * LANDMARK_FEATURES];
    let mut hand = vec![0.0f32; b * padded * 2];
    let mut xyz = vec![0.0f32; b * padded * 3];
    for (i, s) in samples.iter().enumerate() {
        let at = i * padded;
        pixels[at * plane..(at + s.len) * plane].copy_from_slice(&s.pixels);
        for t in 0..s.len {
            let f = (at + t) * LANDMARK_FEATURES;
            landmarks[f..f + LANDMARK_FEATURES].copy_from_slice(&s.landmarks[t]);
            hand[(at + t) * 2..(at + t) * 2 + 2].copy_from_slice(&s.hand[t]);
            for (c, v) in s.target[t].iter().enumerate() {
                xyz[(at + t) * 3 + c] = *v as f32;
            }
        }
    }
    let tensor3 = |data: Vec<f32>, c: usize| {
        Tensor::<3>::from_data(TensorData::new(data, [b, padded, c]), device)
    };
    ClipBatch {
        frames: Tensor::from_data(TensorData::new(pixels, [b, padded, 3, size, size]), device),
        landmarks: tensor3(landmarks, LANDMARK_FEATURES),
        targets: ClipTargets {
            xyz: tensor3(xyz, 3),
            hand: tensor3(hand, 2),
            lengths: samples.iter().map(|s| s.len).collect(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(len: usize, size: usize, base: f32) -> ClipSample {
        ClipSample {
            len,
            pixels: (0..len * 3 * size * size)
                .map(|i| base + i as f32)
                .collect(),
            landmarks: (0..len)
                .map(|t| [base + t as f32; LANDMARK_FEATURES])
                .collect(),
            hand: (0..len).map(|t| [base + t as f32, 0.5]).collect(),
            hand_depth: vec![None; len],
            target: (0..len).map(|t| [t as f64, base as f64, 1.0]).collect(),
        }
    }

    #[test]
    fn pads_with_zeros_and_keeps_lengths() {
        let device = Device::flex();
        let (a, b) = (sample(2, 2, 100.0), sample(3, 2, 200.0));
        let batch = collate(&[&a, &b], 4, 2, &device);
        assert_eq!(batch.frames.dims(), [2, 4, 3, 2, 2]);
        assert_eq!(batch.targets.lengths, vec![2, 3]);
        let px = batch.frames.into_data().try_to_vec::<f32>().unwrap();
        // Clip 0 frame 1 pixel 0 = 100 + 12; clip 0 frame 2 is padding.
        assert_eq!(px[12], 112.0);
        assert!(px[24..48].iter().all(|v| *v == 0.0));
        assert_eq!(px[48], 200.0);
        let hand = batch.targets.hand.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(&hand[..6], &[100.0, 0.5, 101.0, 0.5, 0.0, 0.0]);
        let xyz = batch.targets.xyz.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(&xyz[12..18], &[0.0, 200.0, 1.0, 1.0, 200.0, 1.0]);
        let lm = batch.landmarks.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(lm[LANDMARK_FEATURES], 101.0);
        assert_eq!(lm[2 * LANDMARK_FEATURES], 0.0);
    }

    #[test]
    fn pads_to_the_longest_clip_when_longer_than_asked() {
        let device = Device::flex();
        let a = sample(5, 1, 0.0);
        assert_eq!(collate(&[&a], 3, 1, &device).frames.dims()[1], 5);
    }
}
