//! The GEMV for inputs that are mostly zero (the layer after a ReLU): over `W [K, N]` as given,
//! each nonzero input value scales its weight row into the sums, so the weight rows of zero
//! inputs are never read. Each weight row read is read whole, a contiguous stream. The result is
//! the same f32 product (a skipped term is `0 * w = 0`), summed in another order. At one row the
//! layer is memory-bound, so the bytes it skips are the time it saves (the three heads' second
//! layers read about half their weights). Several rows (streams batched) share each weight row
//! read, in blocks of six rows, but skip only the inputs zero in every row of a block: by four
//! rows that is almost none, and the dense GEMV over `W^T` is as fast at 4 rows and faster at 16
//! (`cargo bench -p egopat3d-kernels --bench kernels -- heads`), where the backbone's time grows
//! with the rows and dwarfs the difference.

use rayon::prelude::*;

use super::gemv::Element;
use super::{Epilogue, store};

/// Weights per task: a call reads its inputs in ranges of about this many weights, one task each
/// (each with its own sums, added in range order). Within a range every row's sums take its
/// inputs in order, one fused multiply-add each (the zeros another row brings in add nothing), so
/// a row's result depends neither on the threads nor on the other rows of the call.
const TASK_VALUES: usize = 1 << 19;

/// Inputs per block that every row of a call works through before the next, so the weight rows
/// one row read are still in L2 for the others.
const K_BLOCK: usize = 16;

/// `out = epilogue(x W + b)` for `m` rows of `x [m, k]` over row-major `w [k, n]` (f32, or bf16
/// widened in registers), reading only the weight rows of each row's nonzero inputs, whole (a
/// contiguous stream each); `simd`: AVX2 + FMA (the caller checked).
#[allow(clippy::too_many_arguments)]
pub(super) fn forward<T: Element>(
    w: &[T],
    [k, n]: [usize; 2],
    x: &[f32],
    m: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    epilogue: Epilogue,
    simd: bool,
) {
    assert!(w.len() == k * n && x.len() == m * k && out.len() == m * n);
    let per_task = TASK_VALUES.div_ceil(n.max(1)).max(K_BLOCK);
    let ranges = k.div_ceil(per_task).max(1);
    let partial = |t: usize| {
        let mut acc = vec![0.0f32; m * n];
        let inputs = t * per_task..((t + 1) * per_task).min(k);
        sums(w, [k, n], x, m, inputs, &mut acc, simd);
        acc
    };
    let mut acc = if ranges == 1 {
        partial(0)
    } else {
        let parts: Vec<Vec<f32>> = (0..ranges).into_par_iter().map(partial).collect();
        let mut parts = parts.into_iter();
        let mut total = parts.next().unwrap_or_default();
        for part in parts {
            total.iter_mut().zip(&part).for_each(|(t, p)| *t += p);
        }
        total
    };
    for (out_row, acc_row) in out
        .chunks_exact_mut(n.max(1))
        .zip(acc.chunks_exact_mut(n.max(1)))
    {
        store(out_row, acc_row, bias, epilogue);
    }
}

/// `acc [m, n] += x[.., inputs] W[inputs, ..]`: block by block of inputs ([`K_BLOCK`], or the
/// whole range for one row), for each block of up to [`ROW_BLOCK`] rows, the inputs nonzero in
/// any of its rows, up to [`GROUP`] weight rows at a time, each read once for all the rows.
fn sums<T: Element>(
    w: &[T],
    [k, n]: [usize; 2],
    x: &[f32],
    m: usize,
    inputs: std::ops::Range<usize>,
    acc: &mut [f32],
    simd: bool,
) {
    let block_len = if m == 1 { inputs.len() } else { K_BLOCK };
    let mut used = Vec::with_capacity(block_len);
    for block in inputs.clone().step_by(block_len.max(1)) {
        let block = block..(block + block_len).min(inputs.end);
        for (b, sums) in acc.chunks_mut(ROW_BLOCK * n.max(1)).enumerate() {
            // The block's rows of x, on the stack: this runs once per block and call.
            let mut rows: [&[f32]; ROW_BLOCK] = [&[]; ROW_BLOCK];
            let first = b * ROW_BLOCK;
            let count = (m - first).min(ROW_BLOCK);
            for (r, row) in rows.iter_mut().take(count).enumerate() {
                *row = &x[(first + r) * k..][..k];
            }
            let rows = &rows[..count];
            used.clear();
            used.extend(
                block
                    .clone()
                    .filter(|&kk| rows.iter().any(|row| row[kk] != 0.0)),
            );
            for group in used.chunks(GROUP) {
                let mut weights: [&[T]; GROUP] = [&[]; GROUP];
                // scale[g * rows + r]: row r's input for the group's weight row g.
                let mut scale = [0.0f32; GROUP * ROW_BLOCK];
                for (g, &kk) in group.iter().enumerate() {
                    weights[g] = &w[kk * n..][..n];
                    for (r, row) in rows.iter().enumerate() {
                        scale[g * count + r] = row[kk];
                    }
                }
                let (weights, scale) = (&weights[..group.len()], &scale[..group.len() * count]);
                #[cfg(target_arch = "x86_64")]
                if simd {
                    // SAFETY: the caller checked AVX2 and FMA; every weight row is `n` long,
                    // `sums` holds `count` rows of `n`.
                    unsafe { avx2::axpy_block(sums, n, weights, scale) };
                    continue;
                }
                let _ = simd;
                for (r, sums_row) in sums.chunks_exact_mut(n.max(1)).enumerate() {
                    axpy_rows(sums_row, weights, (&scale[r..], count), 0);
                }
            }
        }
    }
}

/// Weight rows added per pass over the sums.
const GROUP: usize = 8;

/// Rows of `x` whose sums one pass keeps in registers (each weight row read once for them all).
const ROW_BLOCK: usize = 6;

/// `sums[c] += scale[0] w[0][from + c] + scale[stride] w[1][from + c] + ..` (in that order), in
/// plain Rust.
fn axpy_rows<T: Element>(
    sums: &mut [f32],
    w: &[&[T]],
    (scale, stride): (&[f32], usize),
    from: usize,
) {
    for (c, s) in sums.iter_mut().enumerate() {
        for (g, row) in w.iter().enumerate() {
            *s += scale[g * stride] * row[from + c].value();
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{Element, GROUP, ROW_BLOCK};

    /// `sums [rows, n] += scale W_group` for up to [`GROUP`] weight rows (`scale[g * rows + r]`
    /// multiplies weight row `g` into sums row `r`), on 8-lane vectors: register tiles of `R`
    /// rows x `V` vectors (8 x 8 for one row, down to 6 x 2), each multiply-add fused, the last
    /// `n % 8` columns in plain Rust.
    ///
    /// # Safety
    /// AVX2 and FMA; `sums.len()` a multiple of `n`, at most [`ROW_BLOCK`] rows; every weight
    /// row at least `n` long.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn axpy_block<T: Element>(
        sums: &mut [f32],
        n: usize,
        w: &[&[T]],
        scale: &[f32],
    ) {
        let rows = sums.len() / n.max(1);
        assert!(rows <= ROW_BLOCK && w.len() <= GROUP && scale.len() == w.len() * rows);
        assert!(w.iter().all(|row| row.len() >= n));
        // SAFETY: the checks above, for each register tile shape.
        unsafe {
            match rows {
                0 => {}
                1 => tiles::<T, 1, 8>(sums, n, w, scale),
                2 => tiles::<T, 2, 4>(sums, n, w, scale),
                3 => tiles::<T, 3, 4>(sums, n, w, scale),
                4 => tiles::<T, 4, 2>(sums, n, w, scale),
                5 => tiles::<T, 5, 2>(sums, n, w, scale),
                _ => tiles::<T, 6, 2>(sums, n, w, scale),
            }
        }
    }

    /// [`axpy_block`] for `R` rows in tiles of `8 V` columns, then 8 columns at a time.
    ///
    /// # Safety
    /// As [`axpy_block`], with `sums.len() == R * n`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn tiles<T: Element, const R: usize, const V: usize>(
        sums: &mut [f32],
        n: usize,
        w: &[&[T]],
        scale: &[f32],
    ) {
        let mut s = [[_mm256_setzero_ps(); R]; GROUP];
        for (sg, g) in s.iter_mut().zip(scale.chunks_exact(R)) {
            *sg = std::array::from_fn(|r| _mm256_set1_ps(g[r]));
        }
        let s = &s[..w.len()];
        let p = sums.as_mut_ptr();
        let (wide, body) = (n / (8 * V) * (8 * V), n / 8 * 8);
        // SAFETY (both loops): columns c .. c + 8 V (or + 8) lie within `n`, so within every
        // sums row (`R` rows of `n` from `p`) and every weight row (the caller's guarantee).
        for c in (0..wide).step_by(8 * V) {
            unsafe { step::<T, R, V>(p, n, c, w, s) };
        }
        for c in (wide..body).step_by(8) {
            unsafe { step::<T, R, 1>(p, n, c, w, s) };
        }
        if body < n {
            for (r, row) in sums.chunks_exact_mut(n).enumerate() {
                super::axpy_rows(&mut row[body..], w, (&scale[r..], R), body);
            }
        }
    }

    /// The `R x V` tile at column `c`: sums loaded, every weight row of the group added, stored.
    ///
    /// # Safety
    /// AVX2 and FMA; columns `c .. c + 8 V` inside the `R` sums rows (stride `n`) and every
    /// weight row.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn step<T: Element, const R: usize, const V: usize>(
        p: *mut f32,
        n: usize,
        c: usize,
        w: &[&[T]],
        s: &[[__m256; R]],
    ) {
        // SAFETY: the caller's guarantees.
        unsafe {
            let mut a: [[__m256; V]; R] = std::array::from_fn(|r| {
                std::array::from_fn(|v| _mm256_loadu_ps(p.add(r * n + c + 8 * v)))
            });
            for (row, sr) in w.iter().zip(s) {
                let rp = row.as_ptr().add(c);
                let wv: [__m256; V] = std::array::from_fn(|v| T::load8(rp.add(8 * v)));
                for (ar, sv) in a.iter_mut().zip(sr) {
                    for (av, wvv) in ar.iter_mut().zip(&wv) {
                        *av = _mm256_fmadd_ps(*sv, *wvv, *av);
                    }
                }
            }
            for (r, ar) in a.iter().enumerate() {
                for (v, av) in ar.iter().enumerate() {
                    _mm256_storeu_ps(p.add(r * n + c + 8 * v), *av);
                }
            }
        }
    }
}
