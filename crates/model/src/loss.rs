//! Training losses (config section `[loss]`): the paper's full loss and the ablation "Ori" loss.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, check_shape};
use crate::head::Decoder;
use crate::output::{ClipOutput, stack_decoded};

/// Clip length the reference's `25 / T` weight is normalised to.
pub const REFERENCE_CLIP_LENGTH: f64 = 25.0;

/// Which loss (`loss.kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossKind {
    /// The reference's `rgbloss`: sum_t (25/T)(2 - t/T)(|P - P*|^2 + 0.1 time + 0.1 [seen] hand).
    Full,
    /// The reference's `oriloss`: sum_t (2 - t/T) |P - P*|^2 (no 25/T factor, no time or hand term).
    Ori,
}

/// Config section `[loss]`.
#[derive(Config, Debug)]
pub struct LossConfig {
    /// Full or Ori (`loss.kind`).
    #[config(default = "LossKind::Full")]
    pub kind: LossKind,
    /// Weight of the time term (`loss.time_weight`).
    #[config(default = 0.1)]
    pub time_weight: f64,
    /// Weight of the hand-position term (`loss.hand_weight`).
    #[config(default = 0.1)]
    pub hand_weight: f64,
}

/// Ground truth of a batch of clips padded to T frames.
#[derive(Debug, Clone)]
pub struct ClipTargets {
    /// Target point per frame in that frame's camera, metres, [B, T, 3] (anything on padding).
    pub xyz: Tensor<3>,
    /// 2D hand position per frame (normalized image x, y; zeros when not seen), [B, T, 2].
    pub hand: Tensor<3>,
    /// Real length of each clip (1..=T); frames past it are padding and not scored.
    pub lengths: Vec<usize>,
}

/// The batch loss and its terms, each a [1] tensor already frame-weighted and averaged over the
/// batch: `total = position + time_weight * time + hand_weight * hand`.
#[derive(Debug, Clone)]
pub struct LossParts {
    /// What training minimises.
    pub total: Tensor<1>,
    /// The position (TWR) term alone; the reference's validation loss (`train = False`).
    pub position: Tensor<1>,
    /// The time term (full loss with a non-zero time weight only).
    pub time: Option<Tensor<1>>,
    /// The hand term, counted on frames whose hand position is seen (full loss with a non-zero
    /// hand weight only).
    pub hand: Option<Tensor<1>>,
}

impl LossConfig {
    /// The loss of `output` against `targets`, decoding the heads with `decoder`.
    pub fn loss(
        &self,
        output: &ClipOutput,
        targets: &ClipTargets,
        decoder: &Decoder,
    ) -> Result<LossParts, ModelError> {
        let [batch, frames, bins] = output.x.dims();
        check_shape(
            "target xyz",
            &targets.xyz.dims(),
            &[Some(batch), Some(frames), Some(3)],
            "[B, T, 3]",
        )?;
        check_shape(
            "target hand",
            &targets.hand.dims(),
            &[Some(batch), Some(frames), Some(2)],
            "[B, T, 2]",
        )?;
        check_shape(
            "lengths",
            &[targets.lengths.len()],
            &[Some(batch)],
            "one length per clip",
        )?;
        for (index, &length) in targets.lengths.iter().enumerate() {
            if length == 0 || length > frames {
                return Err(ModelError::Length {
                    index,
                    length,
                    padded: frames,
                });
            }
        }
        let device = output.x.device();
        let frame = FrameWeights::new(self.kind, &targets.lengths, frames, &device);
        // Padding frames get constant scores so their decoding is finite and carries no gradient.
        let pad = frame
            .padding
            .clone()
            .unsqueeze_dim::<3>(2)
            .expand([batch, frames, bins]);
        let mask = |s: &Tensor<3>| s.clone().mask_fill(pad.clone(), 1.0);
        let weighted = |term: Tensor<2>| (term * frame.weights.clone()).sum() / batch as f64;

        let position = stack_decoded(
            decoder,
            [&mask(&output.x), &mask(&output.y), &mask(&output.z)],
        );
        let position = weighted(squared_distance(position, targets.xyz.clone()));
        if self.kind == LossKind::Ori {
            return Ok(LossParts {
                total: position.clone(),
                position,
                time: None,
                hand: None,
            });
        }

        // A term with weight 0 is off (Table I's single-loss rows): its head need not exist.
        let time = (self.time_weight != 0.0)
            .then(|| {
                let scores = output
                    .time
                    .as_ref()
                    .ok_or(ModelError::MissingHead { head: "time" })?;
                let time = decoder.decode(mask(scores));
                Ok(weighted((time - frame.time.clone()).powi_scalar(2)))
            })
            .transpose()?;
        let hand = (self.hand_weight != 0.0)
            .then(|| {
                let hand_x = output
                    .hand_x
                    .as_ref()
                    .ok_or(ModelError::MissingHead { head: "hand-x" })?;
                let hand_y = output
                    .hand_y
                    .as_ref()
                    .ok_or(ModelError::MissingHead { head: "hand-y" })?;
                let hand = stack_decoded(decoder, [&mask(hand_x), &mask(hand_y)]);
                let seen = targets.hand.clone().not_equal_elem(0.0).float();
                let seen =
                    (seen.clone().narrow(2, 0, 1) * seen.narrow(2, 1, 1)).reshape([batch, frames]);
                Ok(weighted(
                    squared_distance(hand, targets.hand.clone()) * seen,
                ))
            })
            .transpose()?;

        let mut total = position.clone();
        if let Some(time) = &time {
            total = total + time.clone().mul_scalar(self.time_weight);
        }
        if let Some(hand) = &hand {
            total = total + hand.clone().mul_scalar(self.hand_weight);
        }
        Ok(LossParts {
            total,
            position,
            time,
            hand,
        })
    }
}

/// |a - b|^2 over the last axis: [B, T, C] x2 -> [B, T].
fn squared_distance(a: Tensor<3>, b: Tensor<3>) -> Tensor<2> {
    let [batch, frames, _] = a.dims();
    (a - b).powi_scalar(2).sum_dim(2).reshape([batch, frames])
}

/// Per-frame constants of a padded batch.
struct FrameWeights {
    /// w[b, t]: (25/T)(2 - t/T) (full) or (2 - t/T) (Ori) on real frames, 0 on padding.
    weights: Tensor<2>,
    /// t/T, the time target.
    time: Tensor<2>,
    /// true on padding frames.
    padding: Tensor<2, Bool>,
}

impl FrameWeights {
    fn new(kind: LossKind, lengths: &[usize], frames: usize, device: &Device) -> Self {
        let mut weights = vec![0.0f32; lengths.len() * frames];
        let mut time = vec![0.0f32; lengths.len() * frames];
        let mut padding = vec![true; lengths.len() * frames];
        for (b, &length) in lengths.iter().enumerate() {
            let n = length as f64;
            let scale = match kind {
                LossKind::Full => REFERENCE_CLIP_LENGTH / n,
                LossKind::Ori => 1.0,
            };
            for t in 0..length {
                let fraction = t as f64 / n;
                weights[b * frames + t] = (scale * (2.0 - fraction)) as f32;
                time[b * frames + t] = fraction as f32;
                padding[b * frames + t] = false;
            }
        }
        let shape = [lengths.len(), frames];
        Self {
            weights: Tensor::from_data(TensorData::new(weights, shape), device),
            time: Tensor::from_data(TensorData::new(time, shape), device),
            padding: Tensor::from_data(TensorData::new(padding, shape), device),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::head::HeadConfig;

    const G: usize = 5;
    /// linspace(-1, 1, 5).
    const GRID: [f64; G] = [-1.0, -0.5, 0.0, 0.5, 1.0];

    /// Scores whose decoding is exactly GRID[bin]: one bin at 1, the rest below the threshold.
    fn one_hot(bin: usize) -> Vec<f32> {
        (0..G).map(|i| if i == bin { 1.0 } else { 0.1 }).collect()
    }

    /// [B, T, G] scores from per-(clip, frame) bins; `None` = padding filled with zeros (would be 0/0).
    fn scores(bins: &[[Option<usize>; 3]], device: &Device) -> Tensor<3> {
        let data: Vec<f32> = bins
            .iter()
            .flatten()
            .flat_map(|b| b.map_or(vec![0.0; G], one_hot))
            .collect();
        Tensor::from_data(TensorData::new(data, [bins.len(), 3, G]), device)
    }

    struct Case {
        output: ClipOutput,
        targets: ClipTargets,
    }

    /// Clip 0: 3 real frames; clip 1: 2 real frames + 1 padding frame.
    fn case(device: &Device) -> Case {
        let s = |b: [[Option<usize>; 3]; 2]| scores(&b, device);
        let output = ClipOutput {
            x: s([[Some(2), Some(3), Some(4)], [Some(1), Some(2), None]]),
            y: s([[Some(1), Some(2), Some(2)], [Some(0), Some(3), None]]),
            z: s([[Some(4), Some(4), Some(3)], [Some(4), Some(4), None]]),
            hand_x: Some(s([[Some(3), Some(3), Some(4)], [Some(2), Some(3), None]])),
            hand_y: Some(s([[Some(2), Some(3), Some(3)], [Some(3), Some(2), None]])),
            time: Some(s([[Some(2), Some(2), Some(3)], [Some(1), Some(3), None]])),
        };
        let xyz = Tensor::from_data(
            [
                [[0.1, -0.4, 0.9], [0.3, 0.0, 1.0], [1.0, 0.2, 0.4]],
                [[-0.5, -1.0, 1.0], [0.2, 0.4, 0.8], [9.0, 9.0, 9.0]],
            ],
            device,
        );
        // Frame (0, 1) has one zero coordinate: not seen. Frame (1, 0): not seen.
        let hand = Tensor::from_data(
            [
                [[0.6, 0.2], [0.3, 0.0], [0.9, 0.4]],
                [[0.0, 0.0], [0.5, 0.1], [0.7, 0.7]],
            ],
            device,
        );
        Case {
            output,
            targets: ClipTargets {
                xyz,
                hand,
                lengths: vec![3, 2],
            },
        }
    }

    /// The loss by hand from METHOD.md, with the decoded values read off the one-hot bins above.
    fn expected(kind: LossKind, time_weight: f64, hand_weight: f64) -> f64 {
        let g = |b: usize| GRID[b];
        // (pred xyz bins, gt xyz, hand pred bins, hand target, time pred bin) per real frame.
        type Frame = ([usize; 3], [f64; 3], [usize; 2], [f64; 2], usize);
        let clips: [&[Frame]; 2] = [
            &[
                ([2, 1, 4], [0.1, -0.4, 0.9], [3, 2], [0.6, 0.2], 2),
                ([3, 2, 4], [0.3, 0.0, 1.0], [3, 3], [0.3, 0.0], 2),
                ([4, 2, 3], [1.0, 0.2, 0.4], [4, 3], [0.9, 0.4], 3),
            ],
            &[
                ([1, 0, 4], [-0.5, -1.0, 1.0], [2, 3], [0.0, 0.0], 1),
                ([2, 3, 4], [0.2, 0.4, 0.8], [3, 2], [0.5, 0.1], 3),
            ],
        ];
        let mut total = 0.0;
        for clip in clips {
            let n = clip.len() as f64;
            for (t, (p, gt, h, ht, tb)) in clip.iter().enumerate() {
                let frac = t as f64 / n;
                let pos: f64 = (0..3).map(|i| (g(p[i]) - gt[i]).powi(2)).sum();
                total += match kind {
                    LossKind::Ori => (2.0 - frac) * pos,
                    LossKind::Full => {
                        let time = (g(*tb) - frac).powi(2);
                        let seen = ht[0] != 0.0 && ht[1] != 0.0;
                        let hand = if seen {
                            (g(h[0]) - ht[0]).powi(2) + (g(h[1]) - ht[1]).powi(2)
                        } else {
                            0.0
                        };
                        25.0 / n * (2.0 - frac) * (pos + time_weight * time + hand_weight * hand)
                    }
                };
            }
        }
        total / 2.0
    }

    fn scalar(t: &Tensor<1>) -> f64 {
        t.clone().into_scalar::<f32>() as f64
    }

    #[test]
    fn full_loss_of_hand_written_clips_matches_the_formula() {
        let device = Device::flex();
        let Case { output, targets } = case(&device);
        let decoder = HeadConfig::new().with_bins(G).decoder(&device).unwrap();
        let parts = LossConfig::new().loss(&output, &targets, &decoder).unwrap();
        let want = expected(LossKind::Full, 0.1, 0.1);
        assert!(
            (scalar(&parts.total) - want).abs() < 1e-4 * want,
            "{} vs {want}",
            scalar(&parts.total)
        );
        let sum = scalar(&parts.position)
            + 0.1 * scalar(parts.time.as_ref().unwrap())
            + 0.1 * scalar(parts.hand.as_ref().unwrap());
        assert!((sum - want).abs() < 1e-4 * want);
    }

    #[test]
    fn ori_loss_drops_time_hand_and_the_length_factor() {
        let device = Device::flex();
        let Case {
            mut output,
            targets,
        } = case(&device);
        (output.hand_x, output.hand_y, output.time) = (None, None, None);
        let decoder = HeadConfig::new().with_bins(G).decoder(&device).unwrap();
        let parts = LossConfig::new()
            .with_kind(LossKind::Ori)
            .loss(&output, &targets, &decoder)
            .unwrap();
        let want = expected(LossKind::Ori, 0.0, 0.0);
        assert!((scalar(&parts.total) - want).abs() < 1e-4 * want);
        assert!(parts.time.is_none() && parts.hand.is_none());
    }

    #[test]
    fn a_zero_weight_drops_its_term_and_needs_no_head() {
        let device = Device::flex();
        let decoder = HeadConfig::new().with_bins(G).decoder(&device).unwrap();
        // Time loss only (Post+Hand+LTime): no hand heads.
        let Case {
            mut output,
            targets,
        } = case(&device);
        (output.hand_x, output.hand_y) = (None, None);
        let parts = LossConfig::new()
            .with_hand_weight(0.0)
            .loss(&output, &targets, &decoder)
            .unwrap();
        let want = expected(LossKind::Full, 0.1, 0.0);
        assert!((scalar(&parts.total) - want).abs() < 1e-4 * want);
        assert!(parts.hand.is_none() && parts.time.is_some());
        // Hand loss only (Post+Hand+LHand): no time head.
        let Case {
            mut output,
            targets,
        } = case(&device);
        output.time = None;
        let parts = LossConfig::new()
            .with_time_weight(0.0)
            .loss(&output, &targets, &decoder)
            .unwrap();
        let want = expected(LossKind::Full, 0.0, 0.1);
        assert!((scalar(&parts.total) - want).abs() < 1e-4 * want);
        assert!(parts.time.is_none() && parts.hand.is_some());
        assert!(
            (want - expected(LossKind::Full, 0.1, 0.1)).abs() > 1e-3,
            "the fixture must tell them apart"
        );
    }

    #[test]
    fn padding_frames_get_no_gradient_and_no_nan() {
        let device = Device::flex().autodiff();
        let Case {
            mut output,
            targets,
        } = case(&device);
        // Frame (0, 0) keeps two bins, so its value depends on the scores.
        let bump = Tensor::<3>::zeros([2, 3, G], &device).slice_assign(
            s![0..1, 0..1, 3..4],
            Tensor::<3>::ones([1, 1, 1], &device).mul_scalar(0.7),
        );
        output.x = (output.x + bump).require_grad();
        let decoder = HeadConfig::new().with_bins(G).decoder(&device).unwrap();
        let parts = LossConfig::new().loss(&output, &targets, &decoder).unwrap();
        assert!(scalar(&parts.total).is_finite());
        let grad = output.x.grad(&parts.total.backward()).unwrap();
        let grad = grad.into_data().try_to_vec::<f32>().unwrap();
        assert!(grad.iter().all(|g| g.is_finite()));
        // Clip 1, frame 2 is padding.
        assert!(grad[(3 + 2) * G..(3 + 3) * G].iter().all(|g| *g == 0.0));
        assert!(grad[..G].iter().any(|g| *g != 0.0));
    }

    #[test]
    fn bad_targets_are_errors() {
        let device = Device::flex();
        let Case {
            mut output,
            mut targets,
        } = case(&device);
        let decoder = HeadConfig::new().with_bins(G).decoder(&device).unwrap();
        targets.lengths = vec![3, 4];
        assert!(matches!(
            LossConfig::new().loss(&output, &targets, &decoder),
            Err(ModelError::Length { index: 1, .. })
        ));
        targets.lengths = vec![3, 0];
        assert!(LossConfig::new().loss(&output, &targets, &decoder).is_err());
        targets.lengths = vec![3, 2];
        output.time = None;
        assert_eq!(
            LossConfig::new()
                .loss(&output, &targets, &decoder)
                .unwrap_err(),
            ModelError::MissingHead { head: "time" }
        );
    }
}
