//! The warp's bilinear sampling, 8 output pixels at a time with AVX2 wherever all four taps of
//! every pixel lie inside the image (CPUs without AVX-512): the same fixed-point arithmetic as
//! [`super::sample`], so the same bytes.

use core::arch::x86_64::*;

use super::{COEF_BITS, INTER_BITS, INTER_TAB_SIZE};

/// Pixels per call.
pub const LANES: usize = 8;

/// Whether this CPU runs [`sample8`].
pub fn available() -> bool {
    is_x86_feature_detected!("avx2")
}

/// Samples the 8 output pixels whose fixed-point source coordinates (1/32 pixel) are `fx`, `fy`
/// from `raw` (RGB, `width` x `height`, rows of `width * 3` bytes) into `dst` (24 bytes, RGB);
/// false, with nothing written, unless every pixel's four taps lie inside the image.
///
/// # Safety
/// AVX2 must be available ([`available`]); `raw` must hold the `width * height * 3` bytes, fewer
/// than 2^31.
#[target_feature(enable = "avx2")]
pub unsafe fn sample8(
    raw: &[u8],
    [width, height]: [i32; 2],
    fx: &[i32; LANES],
    fy: &[i32; LANES],
    dst: &mut [u8; 3 * LANES],
) -> bool {
    let stride = width * 3;
    // SAFETY: the loads read the two 8-value arrays; every gathered 4-byte word starts at most
    // at the last pixel's last tap and ends inside `raw` (checked before gathering).
    unsafe {
        let fx = _mm256_loadu_si256(fx.as_ptr().cast());
        let fy = _mm256_loadu_si256(fy.as_ptr().cast());
        let clamp16 = |v: __m256i| {
            _mm256_max_epi32(
                _mm256_min_epi32(v, _mm256_set1_epi32(i16::MAX as i32)),
                _mm256_set1_epi32(i16::MIN as i32),
            )
        };
        let sx = clamp16(_mm256_srai_epi32::<{ INTER_BITS }>(fx));
        let sy = clamp16(_mm256_srai_epi32::<{ INTER_BITS }>(fy));
        // Inside: 0 <= s < size - 1, as -1 < s and s < size - 1.
        let below = |s: __m256i, size: i32| {
            _mm256_and_si256(
                _mm256_cmpgt_epi32(s, _mm256_set1_epi32(-1)),
                _mm256_cmpgt_epi32(_mm256_set1_epi32(size - 1), s),
            )
        };
        let inside = _mm256_and_si256(below(sx, width), below(sy, height));
        if _mm256_movemask_epi8(inside) != -1 {
            return false;
        }
        let offset = _mm256_add_epi32(
            _mm256_mullo_epi32(sy, _mm256_set1_epi32(stride)),
            _mm256_mullo_epi32(sx, _mm256_set1_epi32(3)),
        );
        let mut offsets = [0i32; LANES];
        _mm256_storeu_si256(offsets.as_mut_ptr().cast(), offset);
        // The last word gathered starts at `offset + stride + 3` and is 4 bytes long.
        let last = offsets.iter().copied().max().unwrap_or(0);
        if last as usize + stride as usize + 7 > raw.len() {
            return false;
        }
        let base = raw.as_ptr().cast::<i32>();
        let gather = |o: __m256i| _mm256_i32gather_epi32::<1>(base, o);
        let next_row = _mm256_add_epi32(offset, _mm256_set1_epi32(stride));
        let three = _mm256_set1_epi32(3);
        let taps = [
            gather(offset),
            gather(_mm256_add_epi32(offset, three)),
            gather(next_row),
            gather(_mm256_add_epi32(next_row, three)),
        ];
        let mask = _mm256_set1_epi32(INTER_TAB_SIZE - 1);
        let (ax, ay) = (_mm256_and_si256(fx, mask), _mm256_and_si256(fy, mask));
        let full = _mm256_set1_epi32(INTER_TAB_SIZE);
        let (bx, by) = (_mm256_sub_epi32(full, ax), _mm256_sub_epi32(full, ay));
        let scale = |a: __m256i, b: __m256i| _mm256_slli_epi32::<5>(_mm256_mullo_epi32(a, b));
        let weights = [scale(by, bx), scale(by, ax), scale(ay, bx), scale(ay, ax)];
        let byte = _mm256_set1_epi32(0xFF);
        let half = _mm256_set1_epi32(1 << (COEF_BITS - 1));
        let mut planes = [[0i32; LANES]; 3];
        for (k, plane) in planes.iter_mut().enumerate() {
            let mut sum = half;
            for (t, w) in taps.iter().zip(&weights) {
                let v =
                    _mm256_and_si256(_mm256_srlv_epi32(*t, _mm256_set1_epi32(8 * k as i32)), byte);
                sum = _mm256_add_epi32(sum, _mm256_mullo_epi32(v, *w));
            }
            // Sums of four products of bytes and weights summing to 2^15: already in 0..=255.
            let v = _mm256_srai_epi32::<{ COEF_BITS }>(sum);
            _mm256_storeu_si256(plane.as_mut_ptr().cast(), v);
        }
        for (i, px) in dst.chunks_exact_mut(3).enumerate() {
            px.copy_from_slice(&[planes[0][i] as u8, planes[1][i] as u8, planes[2][i] as u8]);
        }
        true
    }
}
