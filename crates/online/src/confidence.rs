//! A confidence in [0, 1] from how peaked the x, y, z heads' scores are.
//!
//! The decoding keeps the bins whose score is at least `head.threshold` of the maximum. For one
//! head with G bins of which k are kept, the peakedness is `1 - (k - 1) / (G - 1)`: 1 when only
//! the top bin passes (a sharp, unambiguous peak), 0 when every bin passes (a flat head). The
//! confidence of a prediction is the smallest peakedness of its x, y and z heads (the least
//! certain coordinate). A head whose maximum is not a positive finite number scores 0.

/// Peakedness of one head's scores (see the module docs).
pub fn peakedness(scores: &[f32], threshold: f64) -> f64 {
    let max = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if scores.len() < 2 || !(max.is_finite() && max > 0.0) {
        return 0.0;
    }
    let kept = scores
        .iter()
        .filter(|&&s| f64::from(s / max) >= threshold)
        .count();
    1.0 - (kept.saturating_sub(1)) as f64 / (scores.len() - 1) as f64
}

/// The confidence of one prediction: the smallest peakedness of its x, y, z heads.
pub fn confidence(heads: [&[f32]; 3], threshold: f64) -> f64 {
    heads
        .iter()
        .map(|s| peakedness(s, threshold))
        .fold(1.0, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sharp_peak_is_one_flat_is_zero() {
        assert_eq!(peakedness(&[0.1, 4.0, 0.2, 0.3, 0.0], 0.5), 1.0);
        assert_eq!(peakedness(&[1.0; 5], 0.5), 0.0);
        // s' = [0.25, 1, 0.75, 0.5, 0]: 3 of 5 kept -> 1 - 2/4.
        assert_eq!(peakedness(&[1.0, 4.0, 3.0, 2.0, 0.0], 0.5), 0.5);
        assert_eq!(peakedness(&[-1.0, -2.0], 0.5), 0.0);
        assert_eq!(peakedness(&[f32::NAN, 1.0], 0.5), 1.0);
    }

    #[test]
    fn confidence_is_the_least_certain_head() {
        let sharp = [0.0, 1.0, 0.0];
        let flat = [1.0, 1.0, 1.0];
        assert_eq!(confidence([&sharp, &sharp, &sharp], 0.5), 1.0);
        assert_eq!(confidence([&sharp, &flat, &sharp], 0.5), 0.0);
    }
}
