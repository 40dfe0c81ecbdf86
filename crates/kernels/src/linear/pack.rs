//! Weight packing, done once per layer. f32: `W [K, N]` (Burn's layout) transposed into padded
//! `[N, K]` rows, so one output column's weights are contiguous (the dot-product GEMV streams
//! them; `gemm` reads them as a column-major right-hand side). bf16: AMX's VNNI layout in blocks
//! of 16 output columns, `[N / 16][K / 2][16][2]` (pairs of K rows interleaved), which is both
//! the AMX B operand and a contiguous stream for the bf16 GEMV.

use crate::buffer::AlignedBuf;
use rayon::prelude::*;

/// `W^T` in `D`: f32 (an [`AlignedBuf`]: what the dot-product GEMV streams and `gemm` reads as
/// a column-major right-hand side) or bf16 bit patterns (a `Vec<u16>`: what the AVX2 GEMV widens
/// in registers for a bf16 layer on a CPU without bf16 units, half the bytes). Each of `rows >=
/// n` rows is `stride >= k` values long; padding is zero.
#[derive(Debug, Clone)]
pub(super) struct Transposed<D = AlignedBuf> {
    /// Row `j` (output column `j`) starts at `j * stride`.
    pub data: D,
    /// Values per row (K rounded up to 16).
    pub stride: usize,
    /// Rows (N rounded up to [`super::gemv::F32_COLUMNS`]).
    pub rows: usize,
}

impl Transposed {
    /// Transposes row-major `weight [k, n]`.
    pub fn new(weight: &[f32], k: usize, n: usize) -> Self {
        Self::packed(weight, k, n, AlignedBuf::zeroed, |w| w)
    }
}

impl Transposed<Vec<u16>> {
    /// Transposes row-major `weight [k, n]`, rounding to bf16.
    pub fn bf16(weight: &[f32], k: usize, n: usize) -> Self {
        Self::packed(weight, k, n, |len| vec![0; len], bf16_bits)
    }
}

impl<T: Copy, D: std::ops::DerefMut<Target = [T]>> Transposed<D> {
    /// `weight [k, n]` transposed into `zeroed(len)`, each value through `convert`.
    fn packed(
        weight: &[f32],
        k: usize,
        n: usize,
        zeroed: impl FnOnce(usize) -> D,
        convert: impl Fn(f32) -> T,
    ) -> Self {
        let (stride, rows) = (round_up(k, 16), round_up(n, super::gemv::F32_COLUMNS));
        let mut data = zeroed(stride * rows);
        transpose(weight, k, n, stride, &mut data, convert);
        Self { data, stride, rows }
    }
}

/// `W^T[j * stride + kk] = convert(weight[kk * n + j])` into zero-padded `data`, 16 columns at
/// a time (so reads stay contiguous).
fn transpose<T: Copy>(
    weight: &[f32],
    k: usize,
    n: usize,
    stride: usize,
    data: &mut [T],
    convert: impl Fn(f32) -> T,
) {
    for j0 in (0..n).step_by(16) {
        let cols = (n - j0).min(16);
        for kk in 0..k {
            let src = &weight[kk * n + j0..][..cols];
            for (c, &w) in src.iter().enumerate() {
                data[(j0 + c) * stride + kk] = convert(w);
            }
        }
    }
}

/// f32 `W [K, N]` in panels of `width` columns, `[ceil(N / width), K, width]`, zero-padded, with
/// the bias padded the same way (the register-tiled kernels' B operand: one panel row is `width`
/// contiguous values).
#[derive(Debug, Clone)]
pub(crate) struct Panels {
    /// Panel `p` starts at `p * k * width`.
    pub data: AlignedBuf,
    /// `[ceil(N / width) * width]`.
    pub bias: Vec<f32>,
}

impl Panels {
    /// Packs `w` (`[k, n]` row-major) and `bias` (`[n]`, zeros if absent) in panels of `width`.
    pub fn new(w: &[f32], bias: Option<&[f32]>, k: usize, n: usize, width: usize) -> Self {
        let panels = n.div_ceil(width);
        let mut data = AlignedBuf::zeroed(panels * k * width);
        for (kk, row) in w.chunks_exact(n.max(1)).take(k).enumerate() {
            for (p, cols) in row.chunks(width).enumerate() {
                data[(p * k + kk) * width..][..cols.len()].copy_from_slice(cols);
            }
        }
        let mut padded = vec![0.0; panels * width];
        if let Some(b) = bias {
            padded[..n].copy_from_slice(b);
        }
        Self { data, bias: padded }
    }
}

/// Output columns per VNNI block (one AMX B tile's width, one zmm of f32).
pub(super) const VNNI_COLUMNS: usize = 16;

/// bf16 weights (bit patterns) in VNNI blocks; padding is zero.
#[derive(Debug, Clone)]
pub(super) struct Vnni {
    /// Block `b` (columns `16 b ..`) starts at `b * 16 * k_pad`; within it K pair `p` is the 32
    /// values at `32 p`: `W[2p][j], W[2p + 1][j]` for its 16 columns `j`.
    pub data: Vec<u16>,
    /// K rounded up to [`super::amx::K_STEP`].
    pub k_pad: usize,
}

impl Vnni {
    /// Packs row-major `weight [k, n]`, rounding to bf16; N is padded to [`super::amx::BLOCK`].
    pub fn new(weight: &[f32], k: usize, n: usize) -> Self {
        let k_pad = round_up(k, super::amx::K_STEP);
        let blocks = round_up(n, super::amx::BLOCK) / VNNI_COLUMNS;
        let mut data = vec![0u16; blocks * VNNI_COLUMNS * k_pad];
        // In output order: block b, K pair p, column j, then the pair's two K rows.
        let used = n.div_ceil(VNNI_COLUMNS);
        for (b, block) in data
            .chunks_exact_mut(VNNI_COLUMNS * k_pad)
            .take(used)
            .enumerate()
        {
            let j0 = b * VNNI_COLUMNS;
            let cols = (n - j0).min(VNNI_COLUMNS);
            for (kk, w_row) in weight.chunks_exact(n.max(1)).take(k).enumerate() {
                let pair = &mut block[(kk / 2) * 2 * VNNI_COLUMNS..][..2 * VNNI_COLUMNS];
                for (c, &w) in w_row[j0..j0 + cols].iter().enumerate() {
                    pair[2 * c + kk % 2] = bf16_bits(w);
                }
            }
        }
        Self { data, k_pad }
    }

    /// The values of blocks `b0 .. b0 + count`.
    pub fn blocks(&self, b0: usize, count: usize) -> &[u16] {
        let len = VNNI_COLUMNS * self.k_pad;
        &self.data[b0 * len..(b0 + count) * len]
    }
}

/// `value` rounded up to a positive multiple of `step`.
pub(super) fn round_up(value: usize, step: usize) -> usize {
    value.div_ceil(step).max(1) * step
}

/// `x [m, k]` copied into rows of `k_pad` values (zero padded) and `rows >= m` rows, each row's
/// `k` values converted by `convert_row(source, destination)` (the GEMV's f32 copy, the bf16
/// kernels' [`bf16_row`]); in parallel for large inputs.
pub(super) fn pad_rows<T: Copy + Default + Send>(
    x: &[f32],
    m: usize,
    k: usize,
    k_pad: usize,
    rows: usize,
    convert_row: impl Fn(&[f32], &mut [T]) + Sync,
) -> Vec<T> {
    const CHUNK_ROWS: usize = 64;
    let mut padded = vec![T::default(); rows * k_pad];
    let copy = |(dst, src): (&mut [T], &[f32])| {
        for (d_row, s_row) in dst.chunks_exact_mut(k_pad).zip(src.chunks_exact(k.max(1))) {
            convert_row(s_row, &mut d_row[..k]);
        }
    };
    let src = &x[..m * k];
    if m * k < 1 << 16 {
        copy((&mut padded, src));
    } else {
        padded
            .par_chunks_mut(CHUNK_ROWS * k_pad)
            .zip(src.par_chunks(CHUNK_ROWS * k))
            .for_each(copy);
    }
    padded
}

/// f32 -> bf16 bits, rounding to nearest even (NaN stays a quiet NaN); branch-free so loops over
/// it vectorize.
#[inline(always)]
pub(super) fn bf16_bits(x: f32) -> u16 {
    let bits = x.to_bits();
    let rounded = bits.wrapping_add(0x7fff + ((bits >> 16) & 1)) >> 16;
    if x.is_nan() { 0x7fc0 } else { rounded as u16 }
}

/// `dst = bf16_bits(src)` value by value, 16 at a time on AVX-512 (the same bits). Panics on
/// unequal lengths.
pub(super) fn bf16_row(src: &[f32], dst: &mut [u16]) {
    assert_eq!(src.len(), dst.len(), "bf16 row");
    #[cfg(target_arch = "x86_64")]
    if super::cpu::has_avx512() {
        // SAFETY: AVX-512 F is present; the lengths are equal (asserted).
        unsafe { avx512::bf16_row(src, dst) };
        return;
    }
    dst.iter_mut()
        .zip(src)
        .for_each(|(d, &s)| *d = bf16_bits(s));
}

#[cfg(target_arch = "x86_64")]
pub(super) mod avx512 {
    //! f32 -> bf16 bits, 16 values a step.

    use core::arch::x86_64::*;

    /// [`super::bf16_row`] on AVX-512: [`super::bf16_bits`]'s integer rounding in 32-bit lanes,
    /// NaN lanes set to the quiet NaN, narrowed to 16 bits; the tail in plain Rust.
    ///
    /// # Safety
    /// AVX-512 F; `src` and `dst` of equal length.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn bf16_row(src: &[f32], dst: &mut [u16]) {
        let full = src.len() / 16 * 16;
        for i in (0..full).step_by(16) {
            // SAFETY: values i .. i + 16 lie in both slices.
            unsafe {
                let x = _mm512_loadu_ps(src.as_ptr().add(i));
                _mm256_storeu_si256(dst.as_mut_ptr().add(i).cast(), bf16_lanes(x));
            }
        }
        for (d, &s) in dst[full..].iter_mut().zip(&src[full..]) {
            *d = super::bf16_bits(s);
        }
    }

    /// [`super::bf16_bits`] of 16 lanes.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(in crate::linear) fn bf16_lanes(x: __m512) -> __m256i {
        let bits = _mm512_castps_si512(x);
        let lsb = _mm512_and_si512(_mm512_srli_epi32::<16>(bits), _mm512_set1_epi32(1));
        let half = _mm512_add_epi32(_mm512_set1_epi32(0x7fff), lsb);
        let rounded = _mm512_srli_epi32::<16>(_mm512_add_epi32(bits, half));
        let is_nan = _mm512_cmp_ps_mask::<_CMP_UNORD_Q>(x, x);
        let lanes = _mm512_mask_mov_epi32(rounded, is_nan, _mm512_set1_epi32(0x7fc0));
        _mm512_cvtepi32_epi16(lanes)
    }
}

/// bf16 bits -> f32 (exact).
#[inline(always)]
pub(super) fn bf16_value(bits: u16) -> f32 {
    f32::from_bits(u32::from(bits) << 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bf16_row_rounds_as_bf16_bits_on_every_path() {
        // Ties to even both ways, the largest finite value (rounds to inf), infinities, NaNs of
        // both signs, zeros, subnormals; then a sweep of bit patterns; 16 at a time and a tail.
        let mut values = vec![
            f32::from_bits(0x3f80_8000),
            f32::from_bits(0x3f81_8000),
            f32::from_bits(0x3f80_7fff),
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            0.0,
            -0.0,
            f32::from_bits(1),
            f32::from_bits(0x8000_8000),
        ];
        values.extend((0..4099u32).map(|i| f32::from_bits(i.wrapping_mul(0x9e37_79b9))));
        let mut got = vec![0u16; values.len()];
        bf16_row(&values, &mut got);
        for (i, (&v, &g)) in values.iter().zip(&got).enumerate() {
            assert_eq!(g, bf16_bits(v), "value {i}: {v:e} ({:#010x})", v.to_bits());
        }
        assert_eq!(bf16_bits(f32::from_bits(0x3f80_8000)), 0x3f80);
        assert_eq!(bf16_bits(f32::from_bits(0x3f81_8000)), 0x3f82);
        assert_eq!(bf16_bits(f32::MAX), 0x7f80);
        assert_eq!(bf16_bits(-f32::NAN), 0x7fc0);
    }
}
