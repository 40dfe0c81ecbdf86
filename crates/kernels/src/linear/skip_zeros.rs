//! The GEMV for inputs that are mostly zero (the layer after a ReLU): over `W [K, N]` as given,
//! each nonzero input value scales its weight row into the sums, so the weight rows of zero
//! inputs are never read. Each weight row read is read whole, a contiguous stream. The result is
//! the same f32 product (a skipped term is `0 * w = 0`), summed in another order; at few rows
//! the layer is memory-bound, so the bytes it skips are the time it saves.

use rayon::prelude::*;

use super::gemv::Element;
use super::{Epilogue, store};

/// Weights per task: a call reads its inputs in ranges of about this many weights, one task each
/// (each with its own sums, added in range order, so the result does not depend on the threads).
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

/// `acc [m, n] += x[.., inputs] W[inputs, ..]` over the nonzero inputs of each row, up to
/// [`GROUP`] weight rows at a time; with several rows, block by block of [`K_BLOCK`] inputs.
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
    let mut rows = Vec::with_capacity(block_len);
    for block in inputs.clone().step_by(block_len.max(1)) {
        let block = block..(block + block_len).min(inputs.end);
        for (r, sums) in acc.chunks_exact_mut(n.max(1)).enumerate() {
            let x_row = &x[r * k..][..k];
            rows.clear();
            rows.extend(block.clone().filter(|&kk| x_row[kk] != 0.0));
            for group in rows.chunks(GROUP) {
                let weights: Vec<&[T]> = group.iter().map(|&kk| &w[kk * n..][..n]).collect();
                let scale: Vec<f32> = group.iter().map(|&kk| x_row[kk]).collect();
                #[cfg(target_arch = "x86_64")]
                if simd {
                    // SAFETY: the caller checked AVX2 and FMA; every row is `n` long.
                    unsafe { avx2::axpy_rows(sums, &weights, &scale) };
                    continue;
                }
                let _ = simd;
                axpy_rows(sums, &weights, &scale);
            }
        }
    }
}

/// Weight rows added per pass over the sums.
const GROUP: usize = 8;

/// `sums += scale[0] w[0] + scale[1] w[1] + ..` (in that order), in plain Rust.
fn axpy_rows<T: Element>(sums: &mut [f32], w: &[&[T]], scale: &[f32]) {
    for (c, s) in sums.iter_mut().enumerate() {
        for (row, v) in w.iter().zip(scale) {
            *s += v * row[c].value();
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::Element;

    /// Columns per register tile: 8 vectors of sums, kept in registers while up to
    /// [`super::GROUP`] weight rows are added.
    const TILE: usize = 64;

    /// `super::axpy_rows` on 8-lane vectors, each multiply-add fused (the last `n % 8` columns
    /// in plain Rust).
    ///
    /// # Safety
    /// AVX2 and FMA; at most [`super::GROUP`] rows, each at least `sums.len()` long.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn axpy_rows<T: Element>(sums: &mut [f32], w: &[&[T]], scale: &[f32]) {
        let len = sums.len();
        assert!(w.len() == scale.len() && w.len() <= super::GROUP);
        assert!(w.iter().all(|row| row.len() >= len));
        let s: Vec<__m256> = scale.iter().map(|&v| _mm256_set1_ps(v)).collect();
        let p = sums.as_mut_ptr();
        let (tiles, body) = (len / TILE * TILE, len / 8 * 8);
        for c in (0..tiles).step_by(TILE) {
            // SAFETY: c + TILE <= len, within `sums` and every weight row (asserted).
            unsafe {
                let mut a: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(p.add(c + 8 * i)));
                for (row, sv) in w.iter().zip(&s) {
                    let rp = row.as_ptr().add(c);
                    for (i, ai) in a.iter_mut().enumerate() {
                        *ai = _mm256_fmadd_ps(*sv, T::load8(rp.add(8 * i)), *ai);
                    }
                }
                for (i, ai) in a.iter().enumerate() {
                    _mm256_storeu_ps(p.add(c + 8 * i), *ai);
                }
            }
        }
        for c in (tiles..body).step_by(8) {
            // SAFETY: c + 8 <= body <= len (asserted above).
            unsafe {
                let mut a = _mm256_loadu_ps(p.add(c));
                for (row, sv) in w.iter().zip(&s) {
                    a = _mm256_fmadd_ps(*sv, T::load8(row.as_ptr().add(c)), a);
                }
                _mm256_storeu_ps(p.add(c), a);
            }
        }
        let tail: Vec<&[T]> = w.iter().map(|row| &row[body..]).collect();
        super::axpy_rows(&mut sums[body..], &tail, scale);
    }
}
