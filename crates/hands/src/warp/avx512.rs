//! The warp's bilinear sampling, 16 output pixels at a time with AVX-512 wherever all four taps of
//! every pixel lie inside the image: the same fixed-point arithmetic as [`super::sample`], so the
//! same bytes.

use core::arch::x86_64::*;

use super::{COEF_BITS, INTER_BITS, INTER_TAB_SIZE};

/// Pixels per call.
pub const LANES: usize = 16;

/// Whether this CPU runs [`sample16`].
pub fn available() -> bool {
    is_x86_feature_detected!("avx512f")
}

/// Samples the 16 output pixels whose fixed-point source coordinates (1/32 pixel) are `fx`, `fy`
/// from `raw` (RGB, `width` x `height`, rows of `width * 3` bytes) into `dst` (48 bytes, RGB);
/// false, with nothing written, unless every pixel's four taps lie inside the image.
///
/// # Safety
/// AVX-512F must be available ([`available`]); `raw` must hold the `width * height * 3` bytes,
/// fewer than 2^31.
#[target_feature(enable = "avx512f")]
pub unsafe fn sample16(
    raw: &[u8],
    [width, height]: [i32; 2],
    fx: &[i32; LANES],
    fy: &[i32; LANES],
    dst: &mut [u8; 3 * LANES],
) -> bool {
    let stride = width * 3;
    // SAFETY: the loads read the two 16-value arrays; every gathered 4-byte word starts at most
    // at the last pixel's last tap and ends inside `raw` (checked before gathering).
    unsafe {
        let fx = _mm512_loadu_si512(fx.as_ptr().cast());
        let fy = _mm512_loadu_si512(fy.as_ptr().cast());
        let clamp16 = |v: __m512i| {
            _mm512_max_epi32(
                _mm512_min_epi32(v, _mm512_set1_epi32(i16::MAX as i32)),
                _mm512_set1_epi32(i16::MIN as i32),
            )
        };
        let sx = clamp16(_mm512_srai_epi32::<{ INTER_BITS as u32 }>(fx));
        let sy = clamp16(_mm512_srai_epi32::<{ INTER_BITS as u32 }>(fy));
        let zero = _mm512_setzero_si512();
        let inside = _mm512_cmpge_epi32_mask(sx, zero)
            & _mm512_cmplt_epi32_mask(sx, _mm512_set1_epi32(width - 1))
            & _mm512_cmpge_epi32_mask(sy, zero)
            & _mm512_cmplt_epi32_mask(sy, _mm512_set1_epi32(height - 1));
        if inside != u16::MAX {
            return false;
        }
        let offset = _mm512_add_epi32(
            _mm512_mullo_epi32(sy, _mm512_set1_epi32(stride)),
            _mm512_mullo_epi32(sx, _mm512_set1_epi32(3)),
        );
        // The last word gathered starts at `offset + stride + 3` and is 4 bytes long.
        if _mm512_reduce_max_epi32(offset) as usize + stride as usize + 7 > raw.len() {
            return false;
        }
        let base = raw.as_ptr().cast::<i32>();
        let gather = |o: __m512i| _mm512_i32gather_epi32::<1>(o, base);
        let below = _mm512_add_epi32(offset, _mm512_set1_epi32(stride));
        let three = _mm512_set1_epi32(3);
        let taps = [
            gather(offset),
            gather(_mm512_add_epi32(offset, three)),
            gather(below),
            gather(_mm512_add_epi32(below, three)),
        ];
        let mask = _mm512_set1_epi32(INTER_TAB_SIZE - 1);
        let (ax, ay) = (_mm512_and_si512(fx, mask), _mm512_and_si512(fy, mask));
        let full = _mm512_set1_epi32(INTER_TAB_SIZE);
        let (bx, by) = (_mm512_sub_epi32(full, ax), _mm512_sub_epi32(full, ay));
        let scale = |a: __m512i, b: __m512i| _mm512_slli_epi32::<5>(_mm512_mullo_epi32(a, b));
        let weights = [scale(by, bx), scale(by, ax), scale(ay, bx), scale(ay, ax)];
        let byte = _mm512_set1_epi32(0xFF);
        let half = _mm512_set1_epi32(1 << (COEF_BITS - 1));
        let channel = |k: u32| {
            let mut sum = half;
            for (t, w) in taps.iter().zip(&weights) {
                let v =
                    _mm512_and_si512(_mm512_srlv_epi32(*t, _mm512_set1_epi32(8 * k as i32)), byte);
                sum = _mm512_add_epi32(sum, _mm512_mullo_epi32(v, *w));
            }
            // Sums of four products of bytes and weights summing to 2^15: already in 0..=255.
            _mm512_cvtepi32_epi8(_mm512_srai_epi32::<{ COEF_BITS as u32 }>(sum))
        };
        let planes = [channel(0), channel(1), channel(2)];
        let mut bytes = [[0u8; LANES]; 3];
        for (plane, v) in bytes.iter_mut().zip(planes) {
            _mm_storeu_si128(plane.as_mut_ptr().cast(), v);
        }
        for (i, px) in dst.chunks_exact_mut(3).enumerate() {
            px.copy_from_slice(&[bytes[0][i], bytes[1][i], bytes[2][i]]);
        }
        true
    }
}
