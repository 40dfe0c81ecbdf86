//! LayerNorm over the channel axis of channels-last `[tokens, C]` buffers, as torch's
//! `nn.LayerNorm(C)`: mean, biased variance, `(x - mean) / sqrt(var + eps) * gamma + beta`.
//!
//! Two passes per token (mean, then the squared deviations) in 16-lane AVX-512 where the CPU has
//! it, plain loops otherwise; tokens are split over rayon tasks.

use crate::error::{KernelError, check_weights};
use rayon::prelude::*;

/// Tokens per rayon task (a task then touches at least a few KiB).
const TOKENS_PER_TASK: usize = 64;

/// A LayerNorm with affine parameters.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
    eps: f32,
}

impl LayerNorm {
    /// From `gamma` and `beta` (`[C]` each) and epsilon (torchvision's ConvNeXt: 1e-6).
    pub fn new(what: &str, gamma: &[f32], beta: &[f32], eps: f32) -> Result<Self, KernelError> {
        let c = gamma.len();
        check_weights(&format!("{what}.gamma"), gamma, c, &format!("[{c}]"))?;
        check_weights(&format!("{what}.beta"), beta, c, &format!("[{c}]"))?;
        if c == 0 || !(eps.is_finite() && eps > 0.0) {
            return Err(KernelError::Geometry {
                what: what.to_string(),
                detail: format!(
                    "{c} channels and epsilon {eps}: need at least one channel and a positive epsilon"
                ),
            });
        }
        Ok(Self {
            gamma: gamma.to_vec(),
            beta: beta.to_vec(),
            eps,
        })
    }

    /// Channels C.
    pub fn channels(&self) -> usize {
        self.gamma.len()
    }

    /// Normalizes every `[C]` row of `x` (`[tokens, C]`) in place. Panics if `x.len()` is not a
    /// multiple of C (a caller bug).
    pub fn forward_inplace(&self, x: &mut [f32]) {
        let c = self.channels();
        assert_eq!(x.len() % c, 0, "LayerNorm input length");
        let (avx512, avx2) = (crate::linear::has_avx512(), crate::linear::has_avx2_fma());
        x.par_chunks_mut(c * TOKENS_PER_TASK).for_each(|tokens| {
            for token in tokens.chunks_exact_mut(c) {
                let (gamma, beta, eps) = (&self.gamma[..], &self.beta[..], self.eps);
                #[cfg(target_arch = "x86_64")]
                if avx512 {
                    // SAFETY: AVX-512F is present.
                    unsafe { avx512::normalize(token, gamma, beta, eps) };
                    continue;
                } else if avx2 {
                    // SAFETY: AVX2 and FMA are present.
                    unsafe { avx2::normalize(token, gamma, beta, eps) };
                    continue;
                }
                let _ = (avx512, avx2);
                normalize(token, gamma, beta, eps);
            }
        });
    }
}

/// One token in plain loops (sums in f64).
fn normalize(x: &mut [f32], gamma: &[f32], beta: &[f32], eps: f32) {
    let n = x.len() as f64;
    let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = x
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / n;
    let inv = (1.0 / (var + f64::from(eps)).sqrt()) as f32;
    let mean = mean as f32;
    for ((v, g), b) in x.iter_mut().zip(gamma).zip(beta) {
        *v = (*v - mean) * inv * g + b;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The token normalization on 8-lane vectors (the AVX-512 steps).

    use crate::lanes::sum8;
    use core::arch::x86_64::*;

    /// One token: `x`, `gamma` and `beta` are `[C]` each.
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn normalize(x: &mut [f32], gamma: &[f32], beta: &[f32], eps: f32) {
        let c = x.len();
        assert!(gamma.len() == c && beta.len() == c, "LayerNorm widths");
        let p = x.as_mut_ptr();
        let body = c / 8 * 8;
        // The tail's lanes: `body + l < c` (none when C is a multiple of 8).
        let tail = _mm256_cmpgt_epi32(
            _mm256_set1_epi32((c - body) as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        // SAFETY (all loads and stores): whole vectors lie below `body`, the tail's lanes below
        // `c`; `x`, `gamma` and `beta` all hold `c` values.
        unsafe {
            // `v` of 8 values from `cb`, for each vector of the token (the tail masked, its
            // other lanes zero).
            let load = |q: *const f32, cb: usize| {
                if cb < body {
                    _mm256_loadu_ps(q.add(cb))
                } else {
                    _mm256_maskload_ps(q.add(cb), tail)
                }
            };
            let mut sum = _mm256_setzero_ps();
            for cb in (0..c).step_by(8) {
                sum = _mm256_add_ps(sum, load(p, cb));
            }
            let mean = sum8(sum) / c as f32;
            let mean_v = _mm256_set1_ps(mean);
            let mut squares = _mm256_setzero_ps();
            for cb in (0..c).step_by(8) {
                let mut d = _mm256_sub_ps(load(p, cb), mean_v);
                if cb >= body {
                    // The masked-off lanes hold -mean: zero them.
                    d = _mm256_and_ps(d, _mm256_castsi256_ps(tail));
                }
                squares = _mm256_fmadd_ps(d, d, squares);
            }
            let var = sum8(squares) / c as f32;
            let inv = _mm256_set1_ps(1.0 / (var + eps).sqrt());
            for cb in (0..c).step_by(8) {
                let d = _mm256_sub_ps(load(p, cb), mean_v);
                let (g, b) = (load(gamma.as_ptr(), cb), load(beta.as_ptr(), cb));
                let y = _mm256_fmadd_ps(_mm256_mul_ps(d, inv), g, b);
                if cb < body {
                    _mm256_storeu_ps(p.add(cb), y);
                } else {
                    _mm256_maskstore_ps(p.add(cb), tail, y);
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The AVX-512 token normalization.

    use crate::lanes::mask;
    use core::arch::x86_64::*;

    /// One token: `x`, `gamma` and `beta` are `[C]` each.
    #[target_feature(enable = "avx512f")]
    pub(super) fn normalize(x: &mut [f32], gamma: &[f32], beta: &[f32], eps: f32) {
        let c = x.len();
        assert!(gamma.len() == c && beta.len() == c, "LayerNorm widths");
        let p = x.as_mut_ptr();
        // SAFETY (all loads and stores): lane `cb + l` is enabled only for `cb + l < c`, and
        // `x`, `gamma` and `beta` all hold `c` values.
        unsafe {
            let mut sum = _mm512_setzero_ps();
            for cb in (0..c).step_by(16) {
                sum = _mm512_add_ps(sum, _mm512_maskz_loadu_ps(mask(c - cb), p.add(cb)));
            }
            let mean = _mm512_reduce_add_ps(sum) / c as f32;
            let mean_v = _mm512_set1_ps(mean);
            let mut squares = _mm512_setzero_ps();
            for cb in (0..c).step_by(16) {
                let m = mask(c - cb);
                let d = _mm512_maskz_sub_ps(m, _mm512_maskz_loadu_ps(m, p.add(cb)), mean_v);
                squares = _mm512_fmadd_ps(d, d, squares);
            }
            let var = _mm512_reduce_add_ps(squares) / c as f32;
            let inv = _mm512_set1_ps(1.0 / (var + eps).sqrt());
            for cb in (0..c).step_by(16) {
                let m = mask(c - cb);
                let d = _mm512_sub_ps(_mm512_maskz_loadu_ps(m, p.add(cb)), mean_v);
                let g = _mm512_maskz_loadu_ps(m, gamma.as_ptr().add(cb));
                let b = _mm512_maskz_loadu_ps(m, beta.as_ptr().add(cb));
                let y = _mm512_fmadd_ps(_mm512_mul_ps(d, inv), g, b);
                _mm512_mask_storeu_ps(p.add(cb), m, y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// torch's LayerNorm of one row, in f64.
    fn reference(x: &[f32], gamma: &[f32], beta: &[f32], eps: f64) -> Vec<f64> {
        let n = x.len() as f64;
        let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = x
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        x.iter()
            .zip(gamma.iter().zip(beta))
            .map(|(&v, (&g, &b))| {
                (f64::from(v) - mean) / (var + eps).sqrt() * f64::from(g) + f64::from(b)
            })
            .collect()
    }

    fn check(c: usize, tokens: usize, rng: &mut ChaCha8Rng, portable: bool) {
        let gamma: Vec<f32> = (0..c).map(|_| rng.random_range(0.5..1.5)).collect();
        let beta: Vec<f32> = (0..c).map(|_| rng.random_range(-0.5..0.5)).collect();
        // An offset mean and a small spread, the hard case for the variance.
        let x: Vec<f32> = (0..tokens * c)
            .map(|_| 3.0 + rng.random_range(-0.1..0.1))
            .collect();
        let norm = LayerNorm::new("ln", &gamma, &beta, 1e-6).expect("valid weights");
        let mut got = x.clone();
        if portable {
            for token in got.chunks_exact_mut(c) {
                normalize(token, &gamma, &beta, 1e-6);
            }
        } else {
            norm.forward_inplace(&mut got);
        }
        for (row, out) in x.chunks_exact(c).zip(got.chunks_exact(c)) {
            for (g, w) in out.iter().zip(reference(row, &gamma, &beta, 1e-6)) {
                assert!(
                    (f64::from(*g) - w).abs() <= 1e-4 * (1.0 + w.abs()),
                    "C {c}: {g} vs {w}"
                );
            }
        }
    }

    #[test]
    fn matches_torch_formula() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (c, tokens) in [(96, 130), (17, 5), (768, 3), (8, 1), (3, 70)] {
            check(c, tokens, &mut rng, false);
            check(c, tokens, &mut rng, true);
        }
    }

    #[test]
    fn constant_token_maps_to_beta() {
        let norm = LayerNorm::new("ln", &[2.0; 5], &[0.25; 5], 1e-6).expect("valid weights");
        let mut x = vec![7.0; 10];
        norm.forward_inplace(&mut x);
        assert!(x.iter().all(|&v| v == 0.25));
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(matches!(
            LayerNorm::new("ln", &[1.0; 4], &[0.0; 3], 1e-6),
            Err(KernelError::WeightSize { .. })
        ));
        assert!(matches!(
            LayerNorm::new("ln", &[], &[], 1e-6),
            Err(KernelError::Geometry { .. })
        ));
        assert!(matches!(
            LayerNorm::new("ln", &[1.0], &[0.0], 0.0),
            Err(KernelError::Geometry { .. })
        ));
    }
}
