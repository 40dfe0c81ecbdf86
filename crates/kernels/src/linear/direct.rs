//! A register-blocked AVX-512 f32 kernel for many rows of small layers (the 1x1 convolutions of
//! mobile networks): `W [K, N]` packed once in panels of 32 columns; each microkernel call keeps
//! up to 8 rows x 32 columns of sums in registers over the whole K, then applies bias and
//! epilogue before the single store. Small calls run on the calling thread only (rayon and
//! `gemm` dispatch cost more than the work at these sizes).

use rayon::prelude::*;

use super::{Epilogue, Fused};

/// Columns per packed panel (two AVX-512 vectors).
pub(super) const PANEL: usize = 32;

/// Rows per microkernel call.
#[cfg(target_arch = "x86_64")]
const ROWS: usize = 8;

/// Multiply-adds below which a call runs on the calling thread only (as every call does on a
/// one-thread pool).
const PARALLEL_MIN_MACS: usize = 1 << 22;

/// `W [K, N]` as `[ceil(N / 32), K, 32]`, zero-padded, with the bias padded the same way.
#[derive(Debug, Clone)]
pub(crate) struct Panels {
    data: Vec<f32>,
    bias: Vec<f32>,
}

impl Panels {
    /// Packs `w` (`[k, n]` row-major) and `bias` (`[n]`, zeros if absent).
    pub(super) fn new(w: &[f32], bias: Option<&[f32]>, k: usize, n: usize) -> Self {
        let panels = n.div_ceil(PANEL);
        let mut data = vec![0.0; panels * k * PANEL];
        for (kk, row) in w.chunks_exact(n.max(1)).take(k).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                data[((j / PANEL) * k + kk) * PANEL + j % PANEL] = v;
            }
        }
        let mut padded = vec![0.0; panels * PANEL];
        if let Some(b) = bias {
            padded[..n].copy_from_slice(b);
        }
        Self { data, bias: padded }
    }
}

/// `out[m, n] (=|+=) epilogue(x[m, k] W + b)`, then `fused`, on AVX-512 (the caller checked it
/// is present and the lengths).
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
pub(super) fn forward(
    p: &Panels,
    k: usize,
    n: usize,
    x: &[f32],
    m: usize,
    out: &mut [f32],
    epilogue: Epilogue,
    fused: Fused,
) {
    let run = |first: usize, x: &[f32], out: &mut [f32]| {
        let rows = out.len() / n;
        let input = Rows {
            base: x.as_ptr(),
            step: k,
            offsets: None,
        };
        let fused = Fused {
            residual: fused.residual.map(|r| &r[first * n..(first + rows) * n]),
            prelu: fused.prelu,
        };
        // SAFETY: AVX-512F is present (the caller's check); row `r < rows` of `x` holds `k`
        // values from `r * k`.
        unsafe { rows_on_panels(p, k, n, input, out, epilogue, fused) };
    };
    if m * k * n < PARALLEL_MIN_MACS || rayon::current_num_threads() == 1 {
        run(0, x, out);
        return;
    }
    let tasks = rayon::current_num_threads() * 4;
    let rows_per_task = m.div_ceil(tasks).div_ceil(ROWS) * ROWS;
    out.par_chunks_mut(rows_per_task * n)
        .zip(x.par_chunks(rows_per_task * k))
        .enumerate()
        .for_each(|(i, (o, xs))| run(i * rows_per_task, xs, o));
}

/// Where the input rows of a product lie: value `kk` of row `r` at
/// `base + r * step + offsets[kk]`, or `base + r * step + kk` without a table (rows of K
/// contiguous values). A table gathers a convolution window from a padded image.
#[derive(Clone, Copy)]
pub(crate) struct Rows<'a> {
    /// Row 0, value 0.
    pub(crate) base: *const f32,
    /// Offset between rows.
    pub(crate) step: usize,
    /// Offset of each of the K values in a row.
    pub(crate) offsets: Option<&'a [usize]>,
}

/// `out [rows, n] (=|+=) epilogue(input W + b)`, then `fused` (its residual `[rows, n]` like
/// `out`), on the calling thread.
///
/// # Safety
/// AVX-512F must be available; for every row `r < out.len() / n` and `kk < k`, the value
/// `input` places at row `r`, `kk` must be readable; a table must hold `k` offsets.
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn rows_on_panels(
    p: &Panels,
    k: usize,
    n: usize,
    input: Rows,
    out: &mut [f32],
    epilogue: Epilogue,
    fused: Fused,
) {
    // GELU runs as a pass after the tiles, so the fused work must follow it there.
    let in_tile = epilogue != Epilogue::Gelu;
    let rows = out.len() / n;
    for r0 in (0..rows).step_by(ROWS) {
        let r = (rows - r0).min(ROWS);
        let os = &mut out[r0 * n..(r0 + r) * n];
        let post = avx512::Post {
            residual: match fused.residual {
                Some(res) if in_tile => res[r0 * n..(r0 + r) * n].as_ptr(),
                _ => std::ptr::null(),
            },
            alpha: match fused.prelu {
                Some(alpha) if in_tile => alpha.as_ptr(),
                _ => std::ptr::null(),
            },
        };
        let x = Rows {
            base: input.base.wrapping_add(r0 * input.step),
            ..input
        };
        for panel in 0..n.div_ceil(PANEL) {
            // SAFETY: AVX-512F is present and the `r` rows of `x` are readable (the caller's
            // guarantees); `os` holds `r` rows of `n`, the panel `k * 32` values and the bias 32
            // from `panel * 32`; the residual (if any) `r` rows of `n` and the slopes `n` values.
            unsafe {
                match x.offsets {
                    Some(table) => {
                        avx512::tile_rows::<true>(r, p, k, n, x, table, os, panel, epilogue, post)
                    }
                    None => {
                        avx512::tile_rows::<false>(r, p, k, n, x, &[], os, panel, epilogue, post)
                    }
                }
            }
        }
        if !in_tile {
            crate::activation::gelu_inplace(os);
            let fused = Fused {
                residual: fused.residual.map(|res| &res[r0 * n..(r0 + r) * n]),
                prelu: fused.prelu,
            };
            fused.apply(os, 0, n);
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The 8 x 32 microkernel.

    use super::{Epilogue, PANEL, Panels, Rows};
    use core::arch::x86_64::*;

    /// The fused work of one tile: its residual rows (`R x n`, from column 0) and the PReLU
    /// slopes (`n`), each null when absent.
    #[derive(Clone, Copy)]
    pub(super) struct Post {
        pub(super) residual: *const f32,
        pub(super) alpha: *const f32,
    }

    /// [`tile`] for `r` (1 to 8) rows.
    ///
    /// # Safety
    /// As [`tile`] with `R = r`.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn tile_rows<const TABLE: bool>(
        r: usize,
        p: &Panels,
        k: usize,
        n: usize,
        x: Rows,
        table: &[usize],
        out: &mut [f32],
        panel: usize,
        epilogue: Epilogue,
        post: Post,
    ) {
        // SAFETY: the caller's guarantees, for `R = r`.
        unsafe {
            match r {
                8 => tile::<8, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                7 => tile::<7, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                6 => tile::<6, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                5 => tile::<5, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                4 => tile::<4, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                3 => tile::<3, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                2 => tile::<2, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
                _ => tile::<1, TABLE>(p, k, n, x, table, out, panel, epilogue, post),
            }
        }
    }

    /// `R` rows x panel `panel` (32 columns, the last masked to `n`) of `out`, the input rows
    /// read through `x` (with `table` as its offsets when `TABLE`).
    ///
    /// # Safety
    /// AVX-512F must be available; `x` places `R` readable rows of `k` values (`table` holding
    /// `k` offsets when `TABLE`), `out` holds `R` rows of `n`, and `panel` is below
    /// `ceil(n / 32)`; `post`'s pointers are null or hold `R` rows of `n` (residual) and `n`
    /// values (slopes).
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const R: usize, const TABLE: bool>(
        p: &Panels,
        k: usize,
        n: usize,
        x: Rows,
        table: &[usize],
        out: &mut [f32],
        panel: usize,
        epilogue: Epilogue,
        post: Post,
    ) {
        let j0 = panel * PANEL;
        let width = (n - j0).min(PANEL);
        let m0: __mmask16 = if width >= 16 {
            u16::MAX
        } else {
            (1u16 << width) - 1
        };
        let m1: __mmask16 = if width >= 32 {
            u16::MAX
        } else if width > 16 {
            (1u16 << (width - 16)) - 1
        } else {
            0
        };
        let w = p.data[panel * k * PANEL..(panel + 1) * k * PANEL].as_ptr();
        // SAFETY: every load is inside the panel (`k * 32`), the rows `x` places, the padded
        // bias (`j0 + 32 <= bias.len()`) or, masked to `width`, the rows of `out`.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); 2]; R];
            for kk in 0..k {
                let w0 = _mm512_loadu_ps(w.add(kk * PANEL));
                let w1 = _mm512_loadu_ps(w.add(kk * PANEL + 16));
                let at = x
                    .base
                    .add(if TABLE { *table.get_unchecked(kk) } else { kk });
                for (r, a) in acc.iter_mut().enumerate() {
                    let xv = _mm512_set1_ps(*at.add(r * x.step));
                    a[0] = _mm512_fmadd_ps(xv, w0, a[0]);
                    a[1] = _mm512_fmadd_ps(xv, w1, a[1]);
                }
            }
            let b0 = _mm512_loadu_ps(p.bias.as_ptr().add(j0));
            let b1 = _mm512_loadu_ps(p.bias.as_ptr().add(j0 + 16));
            let (lo, hi) = match epilogue {
                Epilogue::Relu => (0.0, f32::INFINITY),
                Epilogue::Clamp { min, max } => (min, max),
                _ => (f32::NEG_INFINITY, f32::INFINITY),
            };
            let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
            let clamp = matches!(epilogue, Epilogue::Relu | Epilogue::Clamp { .. });
            let (a0, a1) = if post.alpha.is_null() {
                (_mm512_setzero_ps(), _mm512_setzero_ps())
            } else {
                (
                    _mm512_maskz_loadu_ps(m0, post.alpha.add(j0)),
                    _mm512_maskz_loadu_ps(m1, post.alpha.wrapping_add(j0 + 16)),
                )
            };
            let zero = _mm512_setzero_ps();
            let o = out.as_mut_ptr();
            for (r, a) in acc.iter().enumerate() {
                let mut v0 = _mm512_add_ps(a[0], b0);
                let mut v1 = _mm512_add_ps(a[1], b1);
                let dst = o.add(r * n + j0);
                // The second vector's address may lie past `out` (or the residual, or the
                // slopes) when `m1` is empty (never touched: masked).
                if clamp {
                    // The sum second: a NaN sum stays NaN.
                    v0 = _mm512_min_ps(hi, _mm512_max_ps(lo, v0));
                    v1 = _mm512_min_ps(hi, _mm512_max_ps(lo, v1));
                }
                if epilogue == Epilogue::Accumulate {
                    v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, dst));
                    v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, dst.wrapping_add(16)));
                }
                if !post.residual.is_null() {
                    let res = post.residual.add(r * n + j0);
                    v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, res));
                    v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, res.wrapping_add(16)));
                }
                if !post.alpha.is_null() {
                    // max(v, 0) + alpha min(v, 0), the sum second again.
                    v0 = _mm512_fmadd_ps(a0, _mm512_min_ps(zero, v0), _mm512_max_ps(zero, v0));
                    v1 = _mm512_fmadd_ps(a1, _mm512_min_ps(zero, v1), _mm512_max_ps(zero, v1));
                }
                _mm512_mask_storeu_ps(dst, m0, v0);
                _mm512_mask_storeu_ps(dst.wrapping_add(16), m1, v1);
            }
        }
    }
}
