//! GEMV-style kernels for few rows: the weights stream from memory once per call (per 4 input
//! rows). f32 computes dot products of input rows with contiguous `W^T` rows; bf16 broadcasts
//! input values against VNNI blocks of 16 columns, widening bf16 to f32 (inputs stay f32).
//! Columns are split into contiguous ranges, one rayon task each, so all cores pull memory.

use rayon::prelude::*;

use super::pack::{Transposed, VNNI_COLUMNS, Vnni, bf16_value};
use super::{Epilogue, OutRows, store};

/// Columns per unit of f32 work (the AVX-512 kernel's column block; `W^T` rows are padded to a
/// multiple of it).
pub(super) const F32_COLUMNS: usize = 8;

/// Columns per unit of bf16 work (two VNNI blocks).
pub(super) const BF16_COLUMNS: usize = 2 * VNNI_COLUMNS;

/// Multiply-adds below which a call runs on the calling thread only.
const PARALLEL_MIN_MACS: usize = 1 << 19;

/// Rows the AVX-512 kernels handle per pass over a column block.
#[cfg(target_arch = "x86_64")]
const ROW_BLOCK: usize = 4;

/// `out = epilogue(x W + b)` for `m` rows over `n` columns in units of `unit`: `columns(j0,
/// width, acc)` fills `acc [m, width]` with the sums of columns `j0 .. j0 + width` (`width` a
/// multiple of `unit`, possibly reaching into the padding past `n`).
#[allow(clippy::too_many_arguments)]
pub(super) fn forward(
    n: usize,
    m: usize,
    macs: usize,
    unit: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    epilogue: Epilogue,
    columns: impl Fn(usize, usize, &mut [f32]) + Sync,
) {
    let groups = n.div_ceil(unit);
    let tasks = if macs < PARALLEL_MIN_MACS {
        1
    } else {
        (rayon::current_num_threads() * 4).min(groups)
    };
    let groups_per_task = groups.div_ceil(tasks);
    let out = OutRows::new(out, m, n);
    let run = |task: usize| {
        let j0 = task * groups_per_task * unit;
        let j1 = ((task + 1) * groups_per_task * unit).min(n);
        if j0 >= j1 {
            return;
        }
        let width = (j1 - j0).div_ceil(unit) * unit;
        let mut acc = vec![0.0f32; m * width];
        columns(j0, width, &mut acc);
        for (r, acc_row) in acc.chunks_exact_mut(width).enumerate() {
            // SAFETY: tasks own disjoint column ranges [j0, j1), so no two segments overlap.
            let out_row = unsafe { out.segment(r, j0, j1 - j0) };
            store(
                out_row,
                &mut acc_row[..j1 - j0],
                bias.map(|b| &b[j0..j1]),
                epilogue,
            );
        }
    };
    if tasks == 1 {
        run(0);
    } else {
        (0..tasks).into_par_iter().for_each(run);
    }
}

/// The vector instructions an f32 GEMV call runs on (the caller checked the CPU has them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Simd {
    /// Plain Rust.
    None,
    /// AVX2 + FMA.
    Avx2,
    /// AVX-512 F.
    Avx512,
}

/// A `W^T` element the GEMV streams: f32, or bf16 bits widened to f32.
pub(super) trait Element: Copy + Sync {
    /// The value as f32.
    fn value(self) -> f32;

    /// The weights as f32, when they are (what the AVX-512 kernel reads).
    fn as_f32(data: &[Self]) -> Option<&[f32]>;

    /// 8 values from `p` as f32.
    ///
    /// # Safety
    /// AVX2; `p` readable for 8 values.
    #[cfg(target_arch = "x86_64")]
    unsafe fn load8(p: *const Self) -> std::arch::x86_64::__m256;
}

impl Element for f32 {
    #[inline(always)]
    fn value(self) -> f32 {
        self
    }

    fn as_f32(data: &[f32]) -> Option<&[f32]> {
        Some(data)
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load8(p: *const f32) -> std::arch::x86_64::__m256 {
        // SAFETY: the caller's guarantee.
        unsafe { std::arch::x86_64::_mm256_loadu_ps(p) }
    }
}

impl Element for u16 {
    #[inline(always)]
    fn value(self) -> f32 {
        bf16_value(self)
    }

    fn as_f32(_: &[u16]) -> Option<&[f32]> {
        None
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn load8(p: *const u16) -> std::arch::x86_64::__m256 {
        use std::arch::x86_64::*;
        // SAFETY: the caller's guarantees (AVX2; 8 values, 16 bytes, readable).
        unsafe {
            let bits = _mm256_cvtepu16_epi32(_mm_loadu_si128(p.cast()));
            _mm256_castsi256_ps(_mm256_slli_epi32::<16>(bits))
        }
    }
}

/// `out = epilogue(x W + b)` for `m` rows of `x [m, k]` over `W^T` (f32 or bf16), on `simd`,
/// which the caller checked (bf16 `W^T` has no AVX-512 kernel: it runs in plain Rust there).
#[allow(clippy::too_many_arguments)]
pub(super) fn transposed<T: Element, D: std::ops::Deref<Target = [T]> + Sync>(
    w: &Transposed<D>,
    [k, n]: [usize; 2],
    x: &[f32],
    m: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    epilogue: Epilogue,
    simd: Simd,
) {
    forward(
        n,
        m,
        m * k * n,
        F32_COLUMNS,
        out,
        bias,
        epilogue,
        |j0, width, acc| columns(w, k, x, m, (j0, width), acc, simd),
    )
}

/// `acc[r, c] = x[r] . W^T[j0 + c]` for `m` rows of `x [m, k]` and `width` columns (a multiple
/// of [`F32_COLUMNS`] within `w.rows`).
fn columns<T: Element>(
    w: &Transposed<impl std::ops::Deref<Target = [T]>>,
    k: usize,
    x: &[f32],
    m: usize,
    (j0, width): (usize, usize),
    acc: &mut [f32],
    simd: Simd,
) {
    assert!(
        j0 + width <= w.rows
            && w.data.len() >= w.rows * w.stride
            && x.len() == m * k
            && acc.len() == m * width
    );
    #[cfg(target_arch = "x86_64")]
    match (simd, T::as_f32(&w.data)) {
        // SAFETY: the caller checked AVX-512 F; lengths are asserted above.
        (Simd::Avx512, Some(data)) => {
            return unsafe {
                avx512::f32_columns(data.as_ptr(), w.stride, k, x, m, j0, width, acc)
            };
        }
        // SAFETY: the caller checked AVX2 and FMA; lengths are asserted above.
        (Simd::Avx2, _) => {
            return unsafe { avx2::columns(w.data.as_ptr(), w.stride, k, x, m, j0, width, acc) };
        }
        _ => {}
    }
    let _ = simd;
    for c in 0..width {
        let w_row = &w.data[(j0 + c) * w.stride..][..k];
        for (r, x_row) in x.chunks_exact(k.max(1)).take(m).enumerate() {
            acc[r * width + c] = dot(x_row, w_row);
        }
    }
}

/// `x . w` in plain Rust, 16 independent lanes so it vectorizes without reassociation flags.
fn dot<T: Element>(x: &[f32], w: &[T]) -> f32 {
    const LANES: usize = 16;
    let mut lanes = [0.0f32; LANES];
    let (x_body, x_tail) = x.split_at(x.len() / LANES * LANES);
    let (w_body, w_tail) = w.split_at(x_body.len());
    for (xc, wc) in x_body.chunks_exact(LANES).zip(w_body.chunks_exact(LANES)) {
        for l in 0..LANES {
            lanes[l] += xc[l] * wc[l].value();
        }
    }
    for (l, (xv, wv)) in x_tail.iter().zip(w_tail).enumerate() {
        lanes[l] += xv * wv.value();
    }
    lanes.iter().sum()
}

/// bf16: `acc [m, width]` = the sums of columns `j0 .. j0 + width` (a multiple of
/// [`BF16_COLUMNS`] within the packed blocks) for `x_pad [m, w.k_pad]` (zero padded f32 rows).
pub(super) fn bf16_columns(
    w: &Vnni,
    x_pad: &[f32],
    m: usize,
    (j0, width): (usize, usize),
    acc: &mut [f32],
    simd: bool,
) {
    let kp = w.k_pad;
    assert!(x_pad.len() == m * kp && acc.len() == m * width);
    let blocks = w.blocks(j0 / VNNI_COLUMNS, width / VNNI_COLUMNS);
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: the caller checked AVX-512 F; `blocks` holds the `width / 16` blocks of `kp`
        // K values each and the lengths of `x_pad` and `acc` are asserted above.
        unsafe { avx512::bf16_columns(blocks, kp, x_pad, m, width, acc) };
        return;
    }
    let _ = simd;
    for (b, block) in blocks.chunks_exact(VNNI_COLUMNS * kp).enumerate() {
        for (r, x_row) in x_pad.chunks_exact(kp).enumerate() {
            let mut sums = [0.0f32; VNNI_COLUMNS];
            for (pair, x2) in block
                .chunks_exact(2 * VNNI_COLUMNS)
                .zip(x_row.chunks_exact(2))
            {
                for (s, w2) in sums.iter_mut().zip(pair.chunks_exact(2)) {
                    *s += x2[0] * bf16_value(w2[0]) + x2[1] * bf16_value(w2[1]);
                }
            }
            acc[r * width + b * VNNI_COLUMNS..][..VNNI_COLUMNS].copy_from_slice(&sums);
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The f32 dot-product GEMV on 8-lane vectors: blocks of `R` rows x `C` columns whose
    //! `R * C` sums, `R` input vectors and one weight vector fit the 16 ymm registers.

    use std::arch::x86_64::*;

    use super::{Element, ROW_BLOCK};
    use crate::lanes::sum8;

    /// AVX2 version of `super::columns` over `W^T` rows of `ld` elements from `wp` (f32 or
    /// bf16; same contract, lengths checked there).
    ///
    /// # Safety
    /// AVX2 and FMA; `x.len() == m * k`, `acc.len() == m * width`, rows `j0 .. j0 + width` of
    /// `W^T` readable (`ld >= k` rounded up to 16, zero padded), `width` a multiple of 8.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn columns<T: Element>(
        wp: *const T,
        ld: usize,
        k: usize,
        x: &[f32],
        m: usize,
        j0: usize,
        width: usize,
        acc: &mut [f32],
    ) {
        for c0 in (0..width).step_by(8) {
            for r0 in (0..m).step_by(ROW_BLOCK) {
                // SAFETY: rows r0 .. r0 + rows of x, W^T rows j0 + c0 .. j0 + c0 + 8 and the acc
                // block they write are in bounds by the function's contract.
                unsafe {
                    let xp = x.as_ptr().add(r0 * k);
                    let w0 = wp.add((j0 + c0) * ld);
                    let ap = acc.as_mut_ptr().add(r0 * width + c0);
                    match (m - r0).min(ROW_BLOCK) {
                        1 => dots::<T, 1, 8>(xp, k, w0, ld, ap, width),
                        2 => {
                            dots::<T, 2, 4>(xp, k, w0, ld, ap, width);
                            dots::<T, 2, 4>(xp, k, w0.add(4 * ld), ld, ap.add(4), width);
                        }
                        rows => {
                            for c in (0..8).step_by(2) {
                                let (wc, ac) = (w0.add(c * ld), ap.add(c));
                                if rows == 3 {
                                    dots::<T, 3, 2>(xp, k, wc, ld, ac, width);
                                } else {
                                    dots::<T, 4, 2>(xp, k, wc, ld, ac, width);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// `acc[r * ld_acc + c] = x[r * k ..][..k] . w[c * ld_w ..][..k]` for `R` rows, `C` columns.
    ///
    /// # Safety
    /// AVX2 and FMA; `x` readable for `R * k`, `w` for `C * ld_w` (`ld_w >= k` rounded up to 16,
    /// zero padded), `acc` writable at the `R x C` positions.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn dots<T: Element, const R: usize, const C: usize>(
        x: *const f32,
        k: usize,
        w: *const T,
        ld_w: usize,
        acc: *mut f32,
        ld_acc: usize,
    ) {
        let mut sums = [[_mm256_setzero_ps(); C]; R];
        let body = k / 8 * 8;
        for kk in (0..body).step_by(8) {
            // SAFETY: 8 values from kk < body are inside every row of x.
            let xv = std::array::from_fn(|r| unsafe { _mm256_loadu_ps(x.add(r * k + kk)) });
            // SAFETY: W^T rows hold 8 values from kk.
            unsafe { step(&mut sums, xv, w, ld_w, kk) };
        }
        if body < k {
            // The last k - body values of each x row, masked.
            let lanes: [i32; 8] = std::array::from_fn(|l| if body + l < k { -1 } else { 0 });
            // SAFETY: an 8-value array.
            let mask = unsafe { _mm256_loadu_si256(lanes.as_ptr().cast()) };
            // SAFETY: the mask limits each read to its row's k values.
            let xv =
                std::array::from_fn(|r| unsafe { _mm256_maskload_ps(x.add(r * k + body), mask) });
            // SAFETY: W^T rows hold 8 values from body < k (they are padded to 16, zeros past k).
            unsafe { step(&mut sums, xv, w, ld_w, body) };
        }
        for (r, row_sums) in sums.iter().enumerate() {
            for (c, &s) in row_sums.iter().enumerate() {
                // SAFETY: within the R x C block the caller made writable.
                unsafe { *acc.add(r * ld_acc + c) = sum8(s) };
            }
        }
    }

    /// `sums[r][c] += xv[r] * w[c * ld_w + kk ..][..8]`.
    ///
    /// # Safety
    /// AVX2 and FMA; `w` readable for 8 values from `c * ld_w + kk` for every `c < C`.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn step<T: Element, const R: usize, const C: usize>(
        sums: &mut [[__m256; C]; R],
        xv: [__m256; R],
        w: *const T,
        ld_w: usize,
        kk: usize,
    ) {
        for c in 0..C {
            // SAFETY: the caller's guarantee.
            let wv = unsafe { T::load8(w.add(c * ld_w + kk)) };
            for (row, &xr) in sums.iter_mut().zip(&xv) {
                row[c] = _mm256_fmadd_ps(xr, wv, row[c]);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use super::super::pack::VNNI_COLUMNS;
    use super::{BF16_COLUMNS, ROW_BLOCK};

    /// AVX-512 version of `super::columns` over f32 `W^T` rows of `ld` values from `wp` (same
    /// contract, lengths checked there).
    ///
    /// # Safety
    /// AVX-512 F; `x.len() == m * k`, `acc.len() == m * width`, rows `j0 .. j0 + width` of `W^T`
    /// readable (`ld >= k` rounded up to 16, zero padded), `width` a multiple of 8.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn f32_columns(
        wp: *const f32,
        ld: usize,
        k: usize,
        x: &[f32],
        m: usize,
        j0: usize,
        width: usize,
        acc: &mut [f32],
    ) {
        for c0 in (0..width).step_by(8) {
            for r0 in (0..m).step_by(ROW_BLOCK) {
                // SAFETY: rows r0 .. r0 + rows of x, W^T rows j0 + c0 .. j0 + c0 + 8 and the acc
                // block they write are in bounds by the function's contract.
                unsafe {
                    let xp = x.as_ptr().add(r0 * k);
                    let w0 = wp.add((j0 + c0) * ld);
                    let w4 = w0.add(4 * ld);
                    let ap = acc.as_mut_ptr().add(r0 * width + c0);
                    match (m - r0).min(ROW_BLOCK) {
                        1 => dots::<1, 8>(xp, k, w0, ld, ap, width),
                        2 => dots::<2, 8>(xp, k, w0, ld, ap, width),
                        3 => {
                            dots::<3, 4>(xp, k, w0, ld, ap, width);
                            dots::<3, 4>(xp, k, w4, ld, ap.add(4), width);
                        }
                        _ => {
                            dots::<4, 4>(xp, k, w0, ld, ap, width);
                            dots::<4, 4>(xp, k, w4, ld, ap.add(4), width);
                        }
                    }
                }
            }
        }
    }

    /// `acc[r * ld_acc + c] = x[r * k ..][..k] . w[c * ld_w ..][..k]` for `R` rows, `C` columns.
    ///
    /// # Safety
    /// AVX-512 F; `x` readable for `R * k`, `w` for `C * ld_w` (`ld_w >= k` rounded up to 16,
    /// zero padded), `acc` writable at the `R x C` positions.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn dots<const R: usize, const C: usize>(
        x: *const f32,
        k: usize,
        w: *const f32,
        ld_w: usize,
        acc: *mut f32,
        ld_acc: usize,
    ) {
        let mut sums = [[_mm512_setzero_ps(); C]; R];
        for kk in (0..k).step_by(16) {
            let left = k - kk;
            let mask: __mmask16 = if left >= 16 {
                0xffff
            } else {
                (1u16 << left) - 1
            };
            let mut wv = [_mm512_setzero_ps(); C];
            for (c, v) in wv.iter_mut().enumerate() {
                // SAFETY: W^T rows are `ld_w` long, a multiple of 16, so 16 values from kk are
                // in bounds (zeros past k).
                *v = unsafe { _mm512_loadu_ps(w.add(c * ld_w + kk)) };
            }
            for (r, row_sums) in sums.iter_mut().enumerate() {
                // SAFETY: the mask limits the read to row r's k values.
                let xv = unsafe { _mm512_maskz_loadu_ps(mask, x.add(r * k + kk)) };
                for (s, &wc) in row_sums.iter_mut().zip(&wv) {
                    *s = _mm512_fmadd_ps(xv, wc, *s);
                }
            }
        }
        for (r, row_sums) in sums.iter().enumerate() {
            for (c, &s) in row_sums.iter().enumerate() {
                // SAFETY: within the R x C block the caller made writable.
                unsafe { *acc.add(r * ld_acc + c) = _mm512_reduce_add_ps(s) };
            }
        }
    }

    /// AVX-512 version of `super::bf16_columns` (same contract, lengths checked there).
    ///
    /// # Safety
    /// AVX-512 F; `blocks.len() == width / 16 * 16 * kp`, `x_pad.len() == m * kp`,
    /// `acc.len() == m * width`, `width` a multiple of 32, `kp` even.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn bf16_columns(
        blocks: &[u16],
        kp: usize,
        x_pad: &[f32],
        m: usize,
        width: usize,
        acc: &mut [f32],
    ) {
        for c0 in (0..width).step_by(BF16_COLUMNS) {
            for r0 in (0..m).step_by(ROW_BLOCK) {
                // SAFETY: blocks c0 / 16 and c0 / 16 + 1, rows r0 .. r0 + rows of x_pad and the
                // acc block written are in bounds by the function's contract.
                unsafe {
                    let wp = blocks.as_ptr().add(c0 / VNNI_COLUMNS * VNNI_COLUMNS * kp);
                    let xp = x_pad.as_ptr().add(r0 * kp);
                    let ap = acc.as_mut_ptr().add(r0 * width + c0);
                    match (m - r0).min(ROW_BLOCK) {
                        1 => pairs::<1>(wp, kp, xp, ap, width),
                        2 => pairs::<2>(wp, kp, xp, ap, width),
                        3 => pairs::<3>(wp, kp, xp, ap, width),
                        _ => pairs::<4>(wp, kp, xp, ap, width),
                    }
                }
            }
        }
    }

    /// Two VNNI blocks (32 columns) x `R` rows: per K pair, the block's 16 `u32` lanes hold
    /// `W[2p][j]` in the low and `W[2p + 1][j]` in the high half; shifting / masking widens them
    /// to f32, each multiplied by its broadcast input value into separate even / odd sums.
    ///
    /// # Safety
    /// AVX-512 F; `w` readable for two blocks (`32 * kp` values), `x` for `R * kp`, `acc`
    /// writable for `R` rows of 32 at stride `ld_acc`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn pairs<const R: usize>(
        w: *const u16,
        kp: usize,
        x: *const f32,
        acc: *mut f32,
        ld_acc: usize,
    ) {
        let high = _mm512_set1_epi32(0xffff_0000u32 as i32);
        let mut even = [[_mm512_setzero_ps(); 2]; R];
        let mut odd = [[_mm512_setzero_ps(); 2]; R];
        for p in 0..kp / 2 {
            let mut we = [_mm512_setzero_ps(); 2];
            let mut wo = [_mm512_setzero_ps(); 2];
            for b in 0..2 {
                // SAFETY: pair p of block b: 32 values (64 bytes) inside the two blocks.
                let v = unsafe { _mm512_loadu_si512(w.add(b * VNNI_COLUMNS * kp + p * 32).cast()) };
                we[b] = _mm512_castsi512_ps(_mm512_slli_epi32::<16>(v));
                wo[b] = _mm512_castsi512_ps(_mm512_and_si512(v, high));
            }
            for r in 0..R {
                // SAFETY: 2p + 1 < kp, inside row r of x.
                let (xe, xo) = unsafe {
                    (
                        _mm512_set1_ps(*x.add(r * kp + 2 * p)),
                        _mm512_set1_ps(*x.add(r * kp + 2 * p + 1)),
                    )
                };
                for b in 0..2 {
                    even[r][b] = _mm512_fmadd_ps(xe, we[b], even[r][b]);
                    odd[r][b] = _mm512_fmadd_ps(xo, wo[b], odd[r][b]);
                }
            }
        }
        for r in 0..R {
            for b in 0..2 {
                // SAFETY: row r, columns 16 b .. 16 b + 16 of the caller's 32-column block.
                unsafe {
                    _mm512_storeu_ps(
                        acc.add(r * ld_acc + b * VNNI_COLUMNS),
                        _mm512_add_ps(even[r][b], odd[r][b]),
                    );
                }
            }
        }
    }
}
