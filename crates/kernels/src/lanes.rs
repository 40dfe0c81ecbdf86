//! Lane helpers the vector kernels share: the AVX-512 mask of a vector's worth of values or
//! fewer, and the horizontal sum of an AVX vector.

/// Mask of the first `lanes` lanes of a 16-lane vector (all of them for `lanes >= 16`).
#[cfg(target_arch = "x86_64")]
pub(crate) fn mask(lanes: usize) -> core::arch::x86_64::__mmask16 {
    if lanes >= 16 {
        u16::MAX
    } else {
        (1 << lanes) - 1
    }
}

/// The sum of an AVX vector's 8 lanes.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
pub(crate) fn sum8(v: core::arch::x86_64::__m256) -> f32 {
    use core::arch::x86_64::*;
    let four = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let two = _mm_add_ps(four, _mm_movehl_ps(four, four));
    _mm_cvtss_f32(_mm_add_ss(two, _mm_movehdup_ps(two)))
}
