//! A register-blocked AVX-512 f32 kernel for many rows of small layers (the 1x1 convolutions of
//! mobile networks): `W [K, N]` packed once in panels of 32 columns; each microkernel call keeps
//! up to 8 rows x 32 columns of sums in registers over the whole K, then applies bias and
//! epilogue before the single store. Small calls run on the calling thread only (rayon and
//! `gemm` dispatch cost more than the work at these sizes).

use rayon::prelude::*;

use super::Epilogue;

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
pub(super) struct Panels {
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

/// `out[m, n] (=|+=) epilogue(x[m, k] W + b)` on AVX-512 (the caller checked it is present).
#[cfg(target_arch = "x86_64")]
pub(super) fn forward(
    p: &Panels,
    k: usize,
    n: usize,
    x: &[f32],
    m: usize,
    out: &mut [f32],
    epilogue: Epilogue,
) {
    let run = |x: &[f32], out: &mut [f32]| {
        let rows = out.len() / n;
        for r0 in (0..rows).step_by(ROWS) {
            let r = (rows - r0).min(ROWS);
            let xs = &x[r0 * k..(r0 + r) * k];
            let os = &mut out[r0 * n..(r0 + r) * n];
            for panel in 0..n.div_ceil(PANEL) {
                // SAFETY: AVX-512F is present (the caller's check); `xs` holds `r` rows of `k`,
                // `os` `r` rows of `n`, the panel `k * 32` values and the bias 32 from `panel * 32`.
                unsafe {
                    match r {
                        8 => avx512::tile::<8>(p, k, n, xs, os, panel, epilogue),
                        7 => avx512::tile::<7>(p, k, n, xs, os, panel, epilogue),
                        6 => avx512::tile::<6>(p, k, n, xs, os, panel, epilogue),
                        5 => avx512::tile::<5>(p, k, n, xs, os, panel, epilogue),
                        4 => avx512::tile::<4>(p, k, n, xs, os, panel, epilogue),
                        3 => avx512::tile::<3>(p, k, n, xs, os, panel, epilogue),
                        2 => avx512::tile::<2>(p, k, n, xs, os, panel, epilogue),
                        _ => avx512::tile::<1>(p, k, n, xs, os, panel, epilogue),
                    }
                }
            }
            if epilogue == Epilogue::Gelu {
                crate::activation::gelu_inplace(os);
            }
        }
    };
    if m * k * n < PARALLEL_MIN_MACS || rayon::current_num_threads() == 1 {
        run(x, out);
        return;
    }
    let tasks = rayon::current_num_threads() * 4;
    let rows_per_task = m.div_ceil(tasks).div_ceil(ROWS) * ROWS;
    out.par_chunks_mut(rows_per_task * n)
        .zip(x.par_chunks(rows_per_task * k))
        .for_each(|(o, xs)| run(xs, o));
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The 8 x 32 microkernel.

    use super::{Epilogue, PANEL, Panels};
    use core::arch::x86_64::*;

    /// `R` rows x panel `panel` (32 columns, the last masked to `n`) of `out`.
    ///
    /// # Safety
    /// AVX-512F must be available; `x` holds `R` rows of `k`, `out` `R` rows of `n`, and `panel`
    /// is below `ceil(n / 32)`.
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn tile<const R: usize>(
        p: &Panels,
        k: usize,
        n: usize,
        x: &[f32],
        out: &mut [f32],
        panel: usize,
        epilogue: Epilogue,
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
        let xp = x.as_ptr();
        // SAFETY: every load is inside the panel (`k * 32`), the rows of `x` (`R * k`), the
        // padded bias (`j0 + 32 <= bias.len()`) or, masked to `width`, the rows of `out`.
        unsafe {
            let mut acc = [[_mm512_setzero_ps(); 2]; R];
            for kk in 0..k {
                let w0 = _mm512_loadu_ps(w.add(kk * PANEL));
                let w1 = _mm512_loadu_ps(w.add(kk * PANEL + 16));
                for (r, a) in acc.iter_mut().enumerate() {
                    let xv = _mm512_set1_ps(*xp.add(r * k + kk));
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
            let o = out.as_mut_ptr();
            for (r, a) in acc.iter().enumerate() {
                let mut v0 = _mm512_add_ps(a[0], b0);
                let mut v1 = _mm512_add_ps(a[1], b1);
                let dst = o.add(r * n + j0);
                // The second vector's address may lie past `out` when `m1` is empty (never
                // touched: masked).
                if clamp {
                    v0 = _mm512_min_ps(_mm512_max_ps(v0, lo), hi);
                    v1 = _mm512_min_ps(_mm512_max_ps(v1, lo), hi);
                }
                if epilogue == Epilogue::Accumulate {
                    v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, dst));
                    v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, dst.wrapping_add(16)));
                }
                _mm512_mask_storeu_ps(dst, m0, v0);
                _mm512_mask_storeu_ps(dst.wrapping_add(16), m1, v1);
            }
        }
    }
}
