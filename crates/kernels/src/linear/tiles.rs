//! An AVX2 + FMA f32 GEMM for many rows, for CPUs without AVX-512 (where `gemm` reaches 55-90
//! GFLOP/s on ConvNeXt's pointwise shapes of few rows or few channels): `W [K, N]` packed once in
//! panels of 16 columns; each microkernel call keeps 6 rows x 16 columns of sums in 12 registers
//! over the whole K (the input rows read in place, one broadcast value at a time), then applies
//! bias, epilogue (GELU included) and fused work in registers before its single store. Work is
//! split into (row tile, panel group) tasks: a tile's rows stay in L2 while each panel of the
//! group streams past them.

use rayon::prelude::*;

use super::pack::Panels;
use super::{Epilogue, Fused, OutRows};

/// Columns per packed panel (two AVX vectors).
pub(crate) const WIDTH: usize = 16;

/// Rows per microkernel call.
const MR: usize = 6;

/// A row tile's inputs aim to fit this many bytes (half of a 512 KiB L2).
const TILE_BYTES: usize = 256 << 10;

/// Rows per tile at most (a multiple of [`MR`]).
const TILE_MAX_ROWS: usize = 192;

/// Multiply-adds below which a call runs on the calling thread only.
const PARALLEL_MIN_MACS: usize = 1 << 20;

/// `out[m, n] (=|+=) epilogue(x[m, k] W + b)`, then `fused`, on AVX2 + FMA (the caller checked
/// the CPU and every length; `n` is a multiple of 16).
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
pub(super) fn forward(
    p: &Panels,
    [k, n]: [usize; 2],
    x: &[f32],
    m: usize,
    out: &mut [f32],
    epilogue: Epilogue,
    fused: Fused,
) {
    let tile_rows = (TILE_BYTES / (4 * k.max(1)))
        .clamp(MR, TILE_MAX_ROWS)
        .div_ceil(MR)
        * MR;
    let tiles = m.div_ceil(tile_rows);
    let panels = n / WIDTH;
    let threads = rayon::current_num_threads();
    let serial = m * k * n < PARALLEL_MIN_MACS || threads == 1;
    // Enough tasks for every thread: panel groups split the columns when the tiles are few.
    let groups = if serial {
        1
    } else {
        (4 * threads).div_ceil(tiles).min(panels)
    };
    let per_group = panels.div_ceil(groups);
    let out = OutRows::new(out, m, n);
    let run = |task: usize| {
        let (tile, group) = (task / groups, task % groups);
        let r0 = tile * tile_rows;
        let rows = (m - r0).min(tile_rows);
        let first = group * per_group;
        for panel in first..(first + per_group).min(panels) {
            let j0 = panel * WIDTH;
            for b0 in (0..rows).step_by(MR) {
                let r = (rows - b0).min(MR);
                let row = r0 + b0;
                let post = avx2::Post {
                    bias: p.bias[j0..j0 + WIDTH].as_ptr(),
                    epilogue,
                    residual: fused
                        .residual
                        .map_or(std::ptr::null(), |res| res[row * n + j0..].as_ptr()),
                    alpha: fused
                        .prelu
                        .map_or(std::ptr::null(), |a| a[j0..j0 + WIDTH].as_ptr()),
                };
                let panel_data = &p.data[panel * k * WIDTH..(panel + 1) * k * WIDTH];
                // SAFETY: AVX2 + FMA (the caller's check); rows `row .. row + r` of `x` hold
                // `k` values each, the panel `k * 16`; the `r` rows of 16 values from
                // (`row`, `j0`) lie inside `out` at stride `n`, as do the residual's, and no other
                // task or block writes them (tasks own disjoint row tiles x panel groups); the
                // bias and slopes hold 16 values from `j0`.
                unsafe {
                    avx2::block(
                        r,
                        x[row * k..].as_ptr(),
                        k,
                        panel_data.as_ptr(),
                        out.block(row, r, j0, WIDTH),
                        n,
                        &post,
                    )
                };
            }
        }
    };
    let tasks = tiles * groups;
    if serial {
        (0..tasks).for_each(run);
    } else {
        (0..tasks).into_par_iter().for_each(run);
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The 6 x 16 microkernel.

    use super::{Epilogue, MR, WIDTH};
    use crate::activation::avx2::gelu8;
    use core::arch::x86_64::*;

    /// What one block's store applies after the product: the bias (16 values), the epilogue,
    /// then the fused residual (rows at the output's stride from the block's first value) and
    /// PReLU slopes (16 values), each null when absent.
    pub(super) struct Post {
        pub(super) bias: *const f32,
        pub(super) epilogue: Epilogue,
        pub(super) residual: *const f32,
        pub(super) alpha: *const f32,
    }

    /// `r` (1 to 6) rows of one panel: [`run`] for that many.
    ///
    /// # Safety
    /// As [`run`] with `R = r`.
    pub(super) unsafe fn block(
        r: usize,
        x: *const f32,
        k: usize,
        w: *const f32,
        out: *mut f32,
        ld: usize,
        post: &Post,
    ) {
        // SAFETY: the caller's guarantees, for `R = r`.
        unsafe {
            match r {
                MR => run::<MR>(x, k, w, out, ld, post),
                5 => run::<5>(x, k, w, out, ld, post),
                4 => run::<4>(x, k, w, out, ld, post),
                3 => run::<3>(x, k, w, out, ld, post),
                2 => run::<2>(x, k, w, out, ld, post),
                _ => run::<1>(x, k, w, out, ld, post),
            }
        }
    }

    /// `out[r][0..16] (=|+=) post(x[r] W_panel)` for `R` rows: `x` row `r` at `x + r * k`, the
    /// panel `[k, 16]` at `w`, output row `r` at `out + r * ld`.
    ///
    /// # Safety
    /// AVX2 and FMA; `x` readable for `R` rows of `k`, `w` for `16 k` values, `out` (and the
    /// residual, when not null) for 16 values of each of `R` rows at stride `ld`; the bias and
    /// the slopes (when not null) for 16 values.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run<const R: usize>(
        x: *const f32,
        k: usize,
        w: *const f32,
        out: *mut f32,
        ld: usize,
        post: &Post,
    ) {
        let mut acc = [[_mm256_setzero_ps(); 2]; R];
        for kk in 0..k {
            // SAFETY: inside the panel (`kk < k`) and inside row `r` of `x`.
            unsafe {
                let w0 = _mm256_loadu_ps(w.add(kk * WIDTH));
                let w1 = _mm256_loadu_ps(w.add(kk * WIDTH + 8));
                for (r, a) in acc.iter_mut().enumerate() {
                    let xv = _mm256_broadcast_ss(&*x.add(r * k + kk));
                    a[0] = _mm256_fmadd_ps(xv, w0, a[0]);
                    a[1] = _mm256_fmadd_ps(xv, w1, a[1]);
                }
            }
        }
        // SAFETY: the bias holds 16 values.
        let bias = unsafe {
            [
                _mm256_loadu_ps(post.bias),
                _mm256_loadu_ps(post.bias.add(8)),
            ]
        };
        let (lo, hi) = match post.epilogue {
            Epilogue::Relu => (0.0, f32::INFINITY),
            Epilogue::Clamp { min, max } => (min, max),
            _ => (f32::NEG_INFINITY, f32::INFINITY),
        };
        let clamp = matches!(post.epilogue, Epilogue::Relu | Epilogue::Clamp { .. });
        let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
        let zero = _mm256_setzero_ps();
        for (r, a) in acc.iter().enumerate() {
            for (v, (&sum, &b)) in a.iter().zip(&bias).enumerate() {
                let at = r * ld + 8 * v;
                let mut s = _mm256_add_ps(sum, b);
                if clamp {
                    // The sum second: a NaN sum stays NaN.
                    s = _mm256_min_ps(hi, _mm256_max_ps(lo, s));
                }
                // SAFETY: 8 values of row `r` of `out`, the residual and the slopes (the
                // function's contract).
                unsafe {
                    match post.epilogue {
                        Epilogue::Gelu => s = gelu8(s),
                        Epilogue::Accumulate => s = _mm256_add_ps(s, _mm256_loadu_ps(out.add(at))),
                        _ => {}
                    }
                    if !post.residual.is_null() {
                        s = _mm256_add_ps(s, _mm256_loadu_ps(post.residual.add(at)));
                    }
                    if !post.alpha.is_null() {
                        // max(s, 0) + alpha min(s, 0), the sum second again.
                        let alpha = _mm256_loadu_ps(post.alpha.add(8 * v));
                        s = _mm256_fmadd_ps(alpha, _mm256_min_ps(zero, s), _mm256_max_ps(zero, s));
                    }
                    _mm256_storeu_ps(out.add(at), s);
                }
            }
        }
    }
}
