//! Pointwise activations over f32 buffers: exact (erf) GELU and ReLU, AVX-512 where the CPU has it.
//!
//! erf is Eigen's single-precision rational minimax approximation, `x P(x^2) / Q(x^2)` on
//! `[0, 4]`. GELU is evaluated as `x - x t` for `x >= 0` and `x t` for `x < 0`, with the tail
//! `t = Phi(-|x|) = (1 - erf(|x| / sqrt 2)) / 2` (exact subtraction), so it stays within 1e-6 of the
//! f64 value on `[-10, 10]`; beyond `|x| / sqrt 2 >= 3.92`, where erf is 1 in f32, GELU is
//! `max(x, 0)`: +inf to +inf, -inf to 0 (its limit), NaN to NaN.

use std::f32::consts::FRAC_1_SQRT_2;

/// erf's argument is clamped to this (the approximation's range).
const ERF_CLAMP: f32 = 4.0;

/// From this `|x| / sqrt 2` on, erf rounds to 1 in f32 and GELU is `max(x, 0)`.
const ERF_ONE: f32 = 3.92;

/// Odd numerator coefficients, highest power first (x^13 down to x^1, in x^2 steps).
const ERF_NUMERATOR: [f32; 7] = [
    -2.726_142_3e-10,
    2.770_681_4e-8,
    -2.101_024e-6,
    -5.692_506_4e-5,
    -7.349_906_3e-4,
    -2.954_600_1e-3,
    -1.609_603_3e-2,
];

/// Even denominator coefficients, highest power first (x^8 down to x^0).
const ERF_DENOMINATOR: [f32; 5] = [
    -1.456_607_2e-5,
    -2.133_740_6e-4,
    -1.682_827e-3,
    -7.373_329_2e-3,
    -1.426_473_9e-2,
];

/// Exact (erf) GELU in place, x Phi(x), as torch's `nn.GELU()` and Burn's `gelu`.
pub fn gelu_inplace(values: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F (checked just above).
        unsafe { avx512::gelu(values) };
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { avx2::gelu(values) };
        return;
    }
    values.iter_mut().for_each(|v| *v = gelu(*v));
}

/// Exact GELU of each of `x` into `gelu`, and its derivative `Phi(x) + x phi(x)` into
/// `derivative` (the backward pass's two factors, in one pass). Panics on unequal lengths.
pub fn gelu_with_derivative(x: &[f32], gelu: &mut [f32], derivative: &mut [f32]) {
    assert!(
        x.len() == gelu.len() && x.len() == derivative.len(),
        "gelu_with_derivative: {} inputs, {} and {} outputs",
        x.len(),
        gelu.len(),
        derivative.len()
    );
    #[cfg(target_arch = "x86_64")]
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        unsafe { avx2::gelu_with_derivative(x, gelu, derivative) };
        return;
    }
    parts_into(x, gelu, derivative);
}

/// [`gelu_parts`] over slices (a loop LLVM vectorizes for the target features it is compiled
/// with).
#[inline(always)]
fn parts_into(x: &[f32], gelu: &mut [f32], derivative: &mut [f32]) {
    for ((&x, g), d) in x.iter().zip(gelu).zip(derivative) {
        (*g, *d) = gelu_parts(x);
    }
}

/// 1 / sqrt(2 pi), the standard normal density at 0.
const FRAC_1_SQRT_2PI: f32 = 0.398_942_3;

/// Exact GELU of `x` and its derivative, in f32 without branches (so that loops over it
/// vectorize; `mul_add` is one instruction where FMA is enabled, a library call elsewhere): the
/// steps of the portable `gelu` with `phi(x) = exp(-x^2 / 2) / sqrt(2 pi)` from [`exp_neg`].
/// Beyond `|x| / sqrt 2 >= 3.92` GELU is `max(x, 0)` and its derivative the step (the dropped
/// `x phi(x)` is below 5e-7 there); NaN gives NaN for both.
#[inline(always)]
fn gelu_parts(x: f32) -> (f32, f32) {
    let a = x.abs() * FRAC_1_SQRT_2;
    let z = a.min(ERF_CLAMP);
    let z2 = z * z;
    let horner = |coefficients: &[f32]| {
        coefficients
            .iter()
            .fold(0.0, |acc: f32, &c| acc.mul_add(z2, c))
    };
    let erf = z * horner(&ERF_NUMERATOR) / horner(&ERF_DENOMINATOR);
    let tail = 0.5 - 0.5 * erf;
    let positive = x >= 0.0;
    let step = if positive { 1.0 } else { 0.0 };
    let far = a >= ERF_ONE;
    let xt = x * tail;
    let gelu = if far {
        if positive { x } else { 0.0 }
    } else if positive {
        x - xt
    } else {
        xt
    };
    let cdf = if positive { 1.0 - tail } else { tail };
    let derivative = if far {
        step
    } else {
        cdf + x * exp_neg(z2) * FRAC_1_SQRT_2PI
    };
    (gelu, derivative)
}

/// `e^-s` for `s` in [0, 16] in f32: `2^n e^r` with `n` rounded from `-s log2 e` (the
/// 1.5 * 2^23 trick, whose sum's low bits hold `n`), `r = -s - n ln 2` in two parts and
/// `e^r` by its degree-6 Taylor polynomial (relative error below 2e-7 for |r| <= ln 2 / 2).
#[inline(always)]
fn exp_neg(s: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    const TAYLOR: [f32; 7] = [
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ];
    let shifted = -s * std::f32::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (-n).mul_add(LN2_LO, (-n).mul_add(LN2_HI, -s));
    let poly = TAYLOR.iter().fold(0.0, |acc: f32, &c| acc.mul_add(r, c));
    // The sum's bits are 0x4B40_0000 + n; shifted by 23, its constant part leaves the word.
    let scale = f32::from_bits(shifted.to_bits().wrapping_add(127) << 23);
    poly * scale
}

/// ReLU in place (NaN stays NaN, as on the vector paths: a corrupt input stays visible).
pub fn relu_inplace(values: &mut [f32]) {
    values
        .iter_mut()
        .for_each(|v| *v = clamp(*v, 0.0, f32::INFINITY));
}

/// `v` clamped to [min, max]; NaN stays NaN (`f32::max` / `f32::min` would drop it).
pub fn clamp(v: f32, min: f32, max: f32) -> f32 {
    if v < min {
        min
    } else if v > max {
        max
    } else {
        v
    }
}

/// PReLU `x` for x >= 0, `alpha x` below; NaN stays NaN (`max(x, 0) + alpha min(x, 0)` would
/// turn it into 0).
pub fn prelu(x: f32, alpha: f32) -> f32 {
    if x < 0.0 { alpha * x } else { x }
}

/// Exact GELU of one value (the portable path: the vector path's steps, evaluated in f64 so that
/// no FMA is needed for the accuracy).
fn gelu(x: f32) -> f32 {
    let a = x.abs() * FRAC_1_SQRT_2;
    if a >= ERF_ONE {
        return if x >= 0.0 { x } else { 0.0 };
    }
    let a = f64::from(a.min(ERF_CLAMP));
    let a2 = a * a;
    let horner = |coefficients: &[f32]| {
        coefficients
            .iter()
            .fold(0.0, |acc, &c| acc * a2 + f64::from(c))
    };
    let erf = a * horner(&ERF_NUMERATOR) / horner(&ERF_DENOMINATOR);
    let x = f64::from(x);
    let xt = x * (0.5 - 0.5 * erf);
    (if x >= 0.0 { x - xt } else { xt }) as f32
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2 {
    //! GELU on AVX2 and FMA: 8 lanes in intrinsics (the AVX-512 steps), and the branch-free
    //! GELU-with-derivative, which LLVM vectorizes 8 lanes wide.

    use super::{ERF_CLAMP, ERF_DENOMINATOR, ERF_NUMERATOR, ERF_ONE, parts_into};
    use core::arch::x86_64::*;
    use std::f32::consts::FRAC_1_SQRT_2;

    /// GELU of 8 lanes (the same steps as the portable `gelu`).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(crate) fn gelu8(x: __m256) -> __m256 {
        let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), x);
        let a = _mm256_mul_ps(abs, _mm256_set1_ps(FRAC_1_SQRT_2));
        let z = _mm256_min_ps(a, _mm256_set1_ps(ERF_CLAMP));
        let z2 = _mm256_mul_ps(z, z);
        let (p, q) = (horner(&ERF_NUMERATOR, z2), horner(&ERF_DENOMINATOR, z2));
        let erf = _mm256_div_ps(_mm256_mul_ps(z, p), q);
        let half = _mm256_set1_ps(0.5);
        let tail = _mm256_fnmadd_ps(half, erf, half);
        let xt = _mm256_mul_ps(x, tail);
        let positive = _mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_setzero_ps());
        let y = _mm256_blendv_ps(xt, _mm256_sub_ps(x, xt), positive);
        let far = _mm256_cmp_ps::<_CMP_GE_OQ>(a, _mm256_set1_ps(ERF_ONE));
        let relu = _mm256_and_ps(positive, x);
        _mm256_blendv_ps(y, relu, far)
    }

    /// The polynomial of `coefficients` (highest power first) at `z2`, by Horner's rule.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn horner(coefficients: &[f32], z2: __m256) -> __m256 {
        let mut acc = _mm256_set1_ps(coefficients[0]);
        for &c in &coefficients[1..] {
            acc = _mm256_fmadd_ps(acc, z2, _mm256_set1_ps(c));
        }
        acc
    }

    /// GELU in place.
    #[target_feature(enable = "avx2,fma")]
    pub(crate) fn gelu(values: &mut [f32]) {
        let mut chunks = values.chunks_exact_mut(8);
        for chunk in &mut chunks {
            // SAFETY: `chunk` holds exactly 8 f32s.
            unsafe {
                let x = _mm256_loadu_ps(chunk.as_ptr());
                _mm256_storeu_ps(chunk.as_mut_ptr(), gelu8(x));
            }
        }
        let tail = chunks.into_remainder();
        if !tail.is_empty() {
            let mut lanes = [0.0f32; 8];
            lanes[..tail.len()].copy_from_slice(tail);
            // SAFETY: an 8-value array.
            unsafe {
                let x = _mm256_loadu_ps(lanes.as_ptr());
                _mm256_storeu_ps(lanes.as_mut_ptr(), gelu8(x));
            }
            tail.copy_from_slice(&lanes[..tail.len()]);
        }
    }

    /// GELU and its derivative.
    #[target_feature(enable = "avx2,fma")]
    pub(crate) fn gelu_with_derivative(x: &[f32], gelu: &mut [f32], derivative: &mut [f32]) {
        parts_into(x, gelu, derivative);
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    //! The AVX-512 GELU.

    use super::{ERF_CLAMP, ERF_DENOMINATOR, ERF_NUMERATOR, ERF_ONE};
    use core::arch::x86_64::*;
    use std::f32::consts::FRAC_1_SQRT_2;

    /// GELU of 16 lanes (the same steps as the portable `gelu`).
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) fn gelu16(x: __m512) -> __m512 {
        let a = _mm512_mul_ps(_mm512_abs_ps(x), _mm512_set1_ps(FRAC_1_SQRT_2));
        let z = _mm512_min_ps(a, _mm512_set1_ps(ERF_CLAMP));
        let z2 = _mm512_mul_ps(z, z);
        let p = ERF_NUMERATOR[1..]
            .iter()
            .fold(_mm512_set1_ps(ERF_NUMERATOR[0]), |acc, &c| {
                _mm512_fmadd_ps(acc, z2, _mm512_set1_ps(c))
            });
        let q = ERF_DENOMINATOR[1..]
            .iter()
            .fold(_mm512_set1_ps(ERF_DENOMINATOR[0]), |acc, &c| {
                _mm512_fmadd_ps(acc, z2, _mm512_set1_ps(c))
            });
        let erf = _mm512_div_ps(_mm512_mul_ps(z, p), q);
        let half = _mm512_set1_ps(0.5);
        let tail = _mm512_fnmadd_ps(half, erf, half);
        let xt = _mm512_mul_ps(x, tail);
        let positive = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(x, _mm512_setzero_ps());
        let y = _mm512_mask_blend_ps(positive, xt, _mm512_sub_ps(x, xt));
        let far = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(a, _mm512_set1_ps(ERF_ONE));
        let relu = _mm512_maskz_mov_ps(positive, x);
        _mm512_mask_blend_ps(far, y, relu)
    }

    /// GELU in place over a whole slice.
    #[target_feature(enable = "avx512f")]
    pub(crate) fn gelu(values: &mut [f32]) {
        let mut chunks = values.chunks_exact_mut(16);
        for chunk in &mut chunks {
            // SAFETY: `chunk` holds exactly 16 f32s.
            unsafe {
                let x = _mm512_loadu_ps(chunk.as_ptr());
                _mm512_storeu_ps(chunk.as_mut_ptr(), gelu16(x));
            }
        }
        let tail = chunks.into_remainder();
        if !tail.is_empty() {
            let mask: __mmask16 = (1u16 << tail.len()) - 1;
            // SAFETY: the mask enables only the `tail.len()` (< 16) lanes the slice holds.
            unsafe {
                let x = _mm512_maskz_loadu_ps(mask, tail.as_ptr());
                _mm512_mask_storeu_ps(tail.as_mut_ptr(), mask, gelu16(x));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// GELU in f64 through libm's erf.
    fn reference(x: f32) -> f64 {
        let x = f64::from(x);
        0.5 * x * (1.0 + libm::erf(x / std::f64::consts::SQRT_2))
    }

    fn grid() -> Vec<f32> {
        // Step 2^-12 over [-10, 10]: 81921 points, every binade of interest.
        (-40_960..=40_960).map(|i| i as f32 / 4096.0).collect()
    }

    fn max_error(values: &[f32], got: &[f32]) -> f64 {
        values
            .iter()
            .zip(got)
            .map(|(&x, &y)| (f64::from(y) - reference(x)).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn gelu_matches_f64_erf_on_a_dense_grid() {
        let values = grid();
        // The odd length exercises the masked tail of the vector path.
        let mut got = values[..values.len() - 3].to_vec();
        gelu_inplace(&mut got);
        let error = max_error(&values, &got);
        assert!(error <= 1e-6, "vector GELU max abs error {error}");
    }

    #[test]
    fn portable_gelu_matches_f64_erf_on_a_dense_grid() {
        let values = grid();
        let got: Vec<f32> = values.iter().map(|&x| gelu(x)).collect();
        let error = max_error(&values, &got);
        assert!(error <= 1e-6, "portable GELU max abs error {error}");
    }

    /// GELU's derivative in f64: Phi(x) + x phi(x).
    fn derivative_reference(x: f32) -> f64 {
        let x = f64::from(x);
        let cdf = 0.5 * (1.0 + libm::erf(x / std::f64::consts::SQRT_2));
        cdf + x * (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
    }

    #[test]
    fn gelu_with_derivative_matches_f64_on_a_dense_grid() {
        let values = grid();
        for vector in [true, false] {
            let (mut g, mut d) = (vec![0.0; values.len()], vec![0.0; values.len()]);
            if vector {
                gelu_with_derivative(&values, &mut g, &mut d);
            } else {
                parts_into(&values, &mut g, &mut d);
            }
            let error = max_error(&values, &g);
            assert!(
                error <= 1e-6,
                "GELU max abs error {error} (vector {vector})"
            );
            let error = values
                .iter()
                .zip(&d)
                .map(|(&x, &y)| (f64::from(y) - derivative_reference(x)).abs())
                .fold(0.0, f64::max);
            assert!(
                error <= 1e-6,
                "derivative max abs error {error} (vector {vector})"
            );
        }
        let specials = [f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 0.0, -30.0];
        let (mut g, mut d) = ([0.0; 5], [0.0; 5]);
        gelu_with_derivative(&specials, &mut g, &mut d);
        assert_eq!((g[0], d[0]), (f32::INFINITY, 1.0));
        assert_eq!((g[1], d[1]), (0.0, 0.0));
        assert!(g[2].is_nan() && d[2].is_nan());
        assert_eq!((g[3], d[3]), (0.0, 0.5));
        assert_eq!((g[4], d[4]), (0.0, 0.0));
    }

    #[test]
    fn gelu_special_values() {
        let mut v = vec![
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            0.0,
            -0.0,
            1e30,
            -1e30,
        ];
        let portable: Vec<f32> = v.iter().map(|&x| gelu(x)).collect();
        gelu_inplace(&mut v);
        for got in [&v[..], &portable[..]] {
            assert_eq!(got[0], f32::INFINITY);
            assert_eq!(got[1], 0.0);
            assert!(got[2].is_nan());
            assert_eq!(got[3], 0.0);
            assert_eq!(got[4], 0.0);
            assert_eq!(got[5], 1e30);
            assert_eq!(got[6], 0.0);
        }
    }

    #[test]
    fn prelu_scales_negatives_and_keeps_nan() {
        assert_eq!(prelu(-2.0, 0.25), -0.5);
        assert_eq!(prelu(3.0, 0.25), 3.0);
        assert!(prelu(f32::NAN, 0.25).is_nan());
        assert_eq!(prelu(f32::NEG_INFINITY, 0.5), f32::NEG_INFINITY);
    }

    #[test]
    fn relu_clamps_negatives() {
        let mut v = vec![-1.0, 0.0, 2.5, -0.0];
        relu_inplace(&mut v);
        assert_eq!(v, [0.0, 0.0, 2.5, 0.0]);
    }
}
