//! The output heads' bins and their thresholded soft decoding into numbers.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

/// Config section `[head]`: how a head's G scores become one number.
#[derive(Config, Debug)]
pub struct HeadConfig {
    /// G, the number of bins over linspace(-1, 1, G) (`head.bins`; the paper says 1024, the reference uses 5120).
    #[config(default = 5120)]
    pub bins: usize,
    /// Relative threshold: bins whose score is below this fraction of the maximum are dropped (`head.threshold`).
    #[config(default = 0.5)]
    pub threshold: f64,
}

/// Which heads the network has (`model.heads`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Heads {
    /// The action target's x, y, z only (the reference with `LOSS = Ori`; the paper's TWR).
    #[serde(rename = "target", alias = "twr")]
    Target,
    /// x, y, z, hand-x and hand-y (Table I's Post+Hand+LHand: hand-position loss only).
    #[serde(rename = "target+hand", alias = "twr+hand")]
    TargetHand,
    /// x, y, z and time (Table I's Post+Hand+LTime: time loss only).
    #[serde(rename = "target+time", alias = "twr+time")]
    TargetTime,
    /// x, y, z, hand-x, hand-y and time (the reference with `LOSS = RGB_Ori`).
    #[serde(rename = "target+hand+time", alias = "all")]
    TargetHandTime,
}

impl Heads {
    /// The heads for the losses trained: hand-x/hand-y with L^Hand, time with L^Time.
    pub fn for_losses(hand: bool, time: bool) -> Heads {
        match (hand, time) {
            (false, false) => Heads::Target,
            (true, false) => Heads::TargetHand,
            (false, true) => Heads::TargetTime,
            (true, true) => Heads::TargetHandTime,
        }
    }

    /// Whether the hand-x and hand-y heads exist.
    pub fn hand(self) -> bool {
        matches!(self, Heads::TargetHand | Heads::TargetHandTime)
    }

    /// Whether the time head exists.
    pub fn time(self) -> bool {
        matches!(self, Heads::TargetTime | Heads::TargetHandTime)
    }

    /// The set's name as configs write it ("target", "target+hand", ...).
    pub fn name(self) -> &'static str {
        match self {
            Heads::Target => "target",
            Heads::TargetHand => "target+hand",
            Heads::TargetTime => "target+time",
            Heads::TargetHandTime => "target+hand+time",
        }
    }

    /// How many heads (3 to 6).
    pub fn count(self) -> usize {
        3 + 2 * usize::from(self.hand()) + usize::from(self.time())
    }
}

impl HeadConfig {
    /// Checks the values: at least 2 bins, threshold in (0, 1].
    pub fn validate(&self) -> Result<(), ModelError> {
        if self.bins < 2 {
            return Err(ModelError::Config {
                key: "head.bins",
                reason: format!("need at least 2 bins, got {}", self.bins),
            });
        }
        if !(self.threshold > 0.0 && self.threshold <= 1.0) {
            return Err(ModelError::Config {
                key: "head.threshold",
                reason: format!("need a value in (0, 1], got {}", self.threshold),
            });
        }
        Ok(())
    }

    /// The decoder for these bins on `device`.
    pub fn decoder(&self, device: &Device) -> Result<Decoder, ModelError> {
        self.validate()?;
        let grid = grid(self.bins);
        Ok(Decoder {
            grid: Tensor::from_data(TensorData::new(grid, [self.bins]), device),
            threshold: self.threshold,
        })
    }
}

/// linspace(-1, 1, g) as torch computes it (from both ends towards the middle), in f32.
pub fn grid(g: usize) -> Vec<f32> {
    let step = 2.0 / (g - 1) as f64;
    (0..g)
        .map(|i| {
            if i < g / 2 {
                (-1.0 + step * i as f64) as f32
            } else {
                (1.0 - step * (g - 1 - i) as f64) as f32
            }
        })
        .collect()
}

/// Turns scores into values: s' = s / max(s), entries of s' below the threshold set to 0,
/// value = sum(s' g) / sum(s'). Differentiable; the mask is a constant.
#[derive(Debug, Clone)]
pub struct Decoder {
    grid: Tensor<1>,
    threshold: f64,
}

impl Decoder {
    /// Scores [B, T, G] -> values [B, T].
    pub fn decode(&self, scores: Tensor<3>) -> Tensor<2> {
        let [batch, frames, bins] = scores.dims();
        let max = scores.clone().max_dim(2);
        let relative = scores / max;
        // A bool mask carries no gradient: the kept set is a constant of the backward pass.
        let dropped = relative.clone().lower_elem(self.threshold);
        let kept = relative.mask_fill(dropped, 0.0);
        let grid = self
            .grid
            .clone()
            .to_device(&kept.device())
            .reshape([1, 1, bins]);
        let numerator = (kept.clone() * grid).sum_dim(2);
        let denominator = kept.sum_dim(2);
        (numerator / denominator).reshape([batch, frames])
    }

    /// Scores [B, G] -> values [B] (one frame).
    pub fn decode_frame(&self, scores: Tensor<2>) -> Tensor<1> {
        let [batch, bins] = scores.dims();
        self.decode(scores.reshape([batch, 1, bins]))
            .reshape([batch])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: usize = 5;

    fn decoder(device: &Device) -> Decoder {
        HeadConfig::new().with_bins(G).decoder(device).unwrap()
    }

    /// Independent f64 decoding straight from METHOD.md.
    fn decode_by_hand(s: &[f64]) -> f64 {
        let g: Vec<f64> = (0..s.len())
            .map(|i| -1.0 + 2.0 * i as f64 / (s.len() - 1) as f64)
            .collect();
        let max = s.iter().cloned().fold(f64::MIN, f64::max);
        let kept: Vec<f64> = s
            .iter()
            .map(|v| v / max)
            .map(|r| if r < 0.5 { 0.0 } else { r })
            .collect();
        kept.iter().zip(&g).map(|(k, g)| k * g).sum::<f64>() / kept.iter().sum::<f64>()
    }

    #[test]
    fn grid_is_torch_linspace() {
        assert_eq!(grid(5), vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        let g = grid(5120);
        assert_eq!((g[0], g[5119]), (-1.0, 1.0));
        assert!((g[2560] - 1.0 / 5119.0).abs() < 1e-7);
    }

    #[test]
    fn crafted_scores_decode_to_hand_computed_values() {
        let device = Device::flex();
        // Row 1: s' = [0.05, 0.25, 1, 0.75, 0.475]: bins 0 and 0.5 kept -> (0 + 0.75 * 0.5) / 1.75.
        // Row 2: s' = [0.5, 1, 0.25, 0, 0]: 0.5 is not below the threshold -> (-0.5 - 0.5) / 1.5.
        let scores = Tensor::<3>::from_data(
            [[[0.2, 1.0, 4.0, 3.0, 1.9], [2.0, 4.0, 1.0, 0.0, 0.0]]],
            &device,
        );
        let values = decoder(&device)
            .decode(scores)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let expected = [0.375 / 1.75, -1.0 / 1.5];
        for (v, e) in values.iter().zip(expected) {
            assert!((*v as f64 - e).abs() < 1e-6, "{v} vs {e}");
        }
    }

    #[test]
    fn threshold_is_configurable() {
        let device = Device::flex();
        let decoder = HeadConfig::new()
            .with_bins(G)
            .with_threshold(0.2)
            .decoder(&device)
            .unwrap();
        // s' = [0.05, 0.25, 1, 0.75, 0.475]: now 0.25 and 0.475 are kept too.
        let scores = Tensor::<2>::from_data([[0.2, 1.0, 4.0, 3.0, 1.9]], &device);
        let v = decoder.decode_frame(scores).into_scalar::<f32>() as f64;
        let expected = (0.25 * -0.5 + 0.75 * 0.5 + 0.475) / (0.25 + 1.0 + 0.75 + 0.475);
        assert!((v - expected).abs() < 1e-6);
    }

    #[test]
    fn bad_head_config_is_an_error() {
        let device = Device::flex();
        assert!(HeadConfig::new().with_bins(1).decoder(&device).is_err());
        assert!(
            HeadConfig::new()
                .with_threshold(0.0)
                .decoder(&device)
                .is_err()
        );
        assert!(
            HeadConfig::new()
                .with_threshold(f64::NAN)
                .decoder(&device)
                .is_err()
        );
    }

    #[test]
    fn gradient_flows_through_the_decoding_and_matches_finite_differences() {
        let device = Device::flex().autodiff();
        let s = [0.2, 1.0, 4.0, 3.0, 1.9];
        let scores = Tensor::<2>::from_data([s], &device).require_grad();
        let value = decoder(&device).decode_frame(scores.clone());
        let grads = value.sum().backward();
        let grad = scores
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let h = 1e-6;
        for i in 0..G {
            let (mut up, mut down) = (s, s);
            up[i] += h;
            down[i] -= h;
            let fd = (decode_by_hand(&up) - decode_by_hand(&down)) / (2.0 * h);
            assert!(
                (grad[i] as f64 - fd).abs() < 1e-4,
                "bin {i}: {} vs {fd}",
                grad[i]
            );
        }
        // The kept bins move the value; the dropped ones (constant mask) do not.
        assert!(grad[2].abs() > 1e-3 && grad[3].abs() > 1e-3);
        assert_eq!((grad[0], grad[1], grad[4]), (0.0, 0.0, 0.0));
    }
}
