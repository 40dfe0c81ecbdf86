//! An AVX2 + FMA f32 GEMM for many rows, for CPUs without AVX-512 (where `gemm` reaches 55-90
//! GFLOP/s on ConvNeXt's pointwise shapes of few rows or few channels): `W [K, N]` packed once in
//! panels of 16 columns; each microkernel call keeps 6 rows x 16 columns of sums in 12 registers
//! (6 x 8 in the last panel of a layer whose N is 8 past a multiple of 16) over the whole K (the
//! input rows read in place, or gathered through a table of offsets, one broadcast value at a
//! time), then applies bias, epilogue (GELU included) and fused work in registers before its
//! single store. Work is split into (row tile, panel group) tasks: a tile's rows stay in L2 while
//! each panel of the group streams past them.

use std::ops::Range;

use rayon::prelude::*;

use super::direct::InputRows;
use super::pack::Panels;
use super::{Epilogue, Fused, OutRows};

/// Columns per packed panel (two AVX vectors).
pub(crate) const WIDTH: usize = 16;

/// Columns of one AVX vector: N must be a multiple of it.
pub(crate) const LANES: usize = 8;

/// Rows per microkernel call.
const MR: usize = 6;

/// A row tile's inputs aim to fit this many bytes (half of a 512 KiB L2).
const TILE_BYTES: usize = 256 << 10;

/// Rows per tile at most (a multiple of [`MR`]).
const TILE_MAX_ROWS: usize = 192;

/// Multiply-adds below which a call runs on the calling thread only.
const PARALLEL_MIN_MACS: usize = 1 << 20;

/// `out[m, n] (=|+=) epilogue(x[m, k] W + b)`, then `fused`, on AVX2 + FMA (the caller checked
/// the CPU and every length; `n` is a multiple of 8).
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
    let panels = n.div_ceil(WIDTH);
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
        let input = InputRows {
            base: x.as_ptr(),
            step: k,
            offsets: None,
        };
        let (tile, group) = (task / groups, task % groups);
        let r0 = tile * tile_rows;
        let first = group * per_group;
        // SAFETY: AVX2 + FMA (the caller's check); row `r < m` of `x` holds `k` values from
        // `r * k`; tasks own disjoint row tiles x panel groups of `out`.
        unsafe {
            blocks(
                p,
                [k, n],
                input,
                r0..(r0 + tile_rows).min(m),
                first..(first + per_group).min(panels),
                &out,
                epilogue,
                fused,
            )
        };
    };
    let tasks = tiles * groups;
    if serial {
        (0..tasks).for_each(run);
    } else {
        (0..tasks).into_par_iter().for_each(run);
    }
}

/// `out [rows, n] (=|+=) epilogue(input W + b)`, then `fused` (its residual `[rows, n]` like
/// `out`), on the calling thread: a convolution's rows gathered from a padded image.
///
/// # Safety
/// AVX2 and FMA must be available; for every row `r < out.len() / n` and `kk < k`, the value
/// `input` places at row `r`, `kk` must be readable; a table must hold `k` offsets; `n` is a
/// multiple of 8.
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn rows_on_panels(
    p: &Panels,
    k: usize,
    n: usize,
    input: InputRows,
    out: &mut [f32],
    epilogue: Epilogue,
    fused: Fused,
) {
    let rows = out.len() / n;
    let out = OutRows::new(out, rows, n);
    // SAFETY: the caller's guarantees; this call alone writes `out`.
    unsafe {
        blocks(
            p,
            [k, n],
            input,
            0..rows,
            0..n.div_ceil(WIDTH),
            &out,
            epilogue,
            fused,
        )
    };
}

/// Rows `rows` of `out` (and of `input`, `fused.residual`) over the panels `panels`, [`MR`] rows
/// per microkernel call.
///
/// # Safety
/// AVX2 and FMA; `input` places the rows `rows` of `k` readable values (a table holding `k`
/// offsets); no other live access overlaps these rows x panels of `out`; `n` is a multiple of 8.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
unsafe fn blocks(
    p: &Panels,
    [k, n]: [usize; 2],
    input: InputRows,
    rows: Range<usize>,
    panels: Range<usize>,
    out: &OutRows,
    epilogue: Epilogue,
    fused: Fused,
) {
    for panel in panels {
        let j0 = panel * WIDTH;
        let width = (n - j0).min(WIDTH);
        for row in rows.clone().step_by(MR) {
            let r = (rows.end - row).min(MR);
            let post = avx2::Post {
                bias: p.bias[j0..j0 + WIDTH].as_ptr(),
                epilogue,
                residual: fused
                    .residual
                    .map_or(std::ptr::null(), |res| res[row * n + j0..].as_ptr()),
                alpha: fused
                    .prelu
                    .map_or(std::ptr::null(), |a| a[j0..j0 + width].as_ptr()),
            };
            let x = InputRows {
                base: input.base.wrapping_add(row * input.step),
                ..input
            };
            let panel_data = &p.data[panel * k * WIDTH..(panel + 1) * k * WIDTH];
            // SAFETY: the `r` rows of `x` from `row` hold `k` values each (the caller's
            // guarantee), the panel `k * 16`; the `r` rows of `width` values from (`row`, `j0`)
            // lie inside `out` at stride `n`, as do the residual's, and no other live access
            // overlaps them (the caller's guarantee); the bias holds 16 values from `j0` (padded
            // panels), the slopes `width`.
            unsafe {
                avx2::Block {
                    x,
                    k,
                    w: panel_data.as_ptr(),
                    out: out.block(row, r, j0, width),
                    ld: n,
                    post,
                }
                .run(r, width)
            };
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The 6 x 16 (and 6 x 8) microkernels.

    use super::{Epilogue, InputRows, LANES, MR, WIDTH};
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

    /// One microkernel call's operands: value `kk` of row `r` where `x` places it
    /// (`x.base + r * x.step`, plus `kk` or its offset in the table), the panel `[k, 16]` at
    /// `w`, output row `r` at `out + r * ld`, and what its store applies.
    pub(super) struct Block<'a> {
        pub(super) x: InputRows<'a>,
        pub(super) k: usize,
        pub(super) w: *const f32,
        pub(super) out: *mut f32,
        pub(super) ld: usize,
        pub(super) post: Post,
    }

    impl Block<'_> {
        /// `r` (1 to 6) rows of the panel's first `width` (8 or 16) columns: [`run`] for that
        /// many, its input rows read in place or through `x`'s table.
        ///
        /// # Safety
        /// As [`run`] with `R = r`, `V = width / 8`.
        pub(super) unsafe fn run(&self, r: usize, width: usize) {
            // SAFETY: the caller's guarantees.
            unsafe {
                match (width == WIDTH, self.x.offsets.is_some()) {
                    (true, false) => self.rows::<2, false>(r),
                    (true, true) => self.rows::<2, true>(r),
                    (false, false) => self.rows::<1, false>(r),
                    (false, true) => self.rows::<1, true>(r),
                }
            }
        }

        /// [`run`] for `r` rows of `V` vectors, the table or not.
        ///
        /// # Safety
        /// As [`run`] with `R = r`.
        unsafe fn rows<const V: usize, const TABLE: bool>(&self, r: usize) {
            // SAFETY: the caller's guarantees, for `R = r`.
            unsafe {
                match r {
                    MR => run::<MR, V, TABLE>(self),
                    5 => run::<5, V, TABLE>(self),
                    4 => run::<4, V, TABLE>(self),
                    3 => run::<3, V, TABLE>(self),
                    2 => run::<2, V, TABLE>(self),
                    _ => run::<1, V, TABLE>(self),
                }
            }
        }
    }

    /// `out[r][0..8 V] (=|+=) post(x[r] W_panel)` for the `R` rows of `b` (its table of offsets
    /// when `TABLE`; the panel's first `8 V` columns read).
    ///
    /// # Safety
    /// AVX2 and FMA; `b.x` readable for `R` rows of `k` (its table holding `k` offsets when
    /// `TABLE`), `b.w` for `16 k` values, `b.out` (and the residual, when not null) for `8 V`
    /// values of each of `R` rows at stride `ld`; the bias for 16 values and the slopes (when
    /// not null) for `8 V`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn run<const R: usize, const V: usize, const TABLE: bool>(b: &Block) {
        let Block {
            x,
            k,
            w,
            out,
            ld,
            ref post,
        } = *b;
        let table = x.offsets.unwrap_or(&[]);
        let mut acc = [[_mm256_setzero_ps(); V]; R];
        for kk in 0..k {
            // SAFETY: inside the panel (`kk < k`), inside the table (`k` offsets when `TABLE`)
            // and at value `kk` of row `r` of `x`.
            unsafe {
                let wv: [__m256; V] =
                    std::array::from_fn(|v| _mm256_loadu_ps(w.add(kk * WIDTH + LANES * v)));
                let at = x
                    .base
                    .add(if TABLE { *table.get_unchecked(kk) } else { kk });
                for (r, a) in acc.iter_mut().enumerate() {
                    let xv = _mm256_broadcast_ss(&*at.add(r * x.step));
                    for v in 0..V {
                        a[v] = _mm256_fmadd_ps(xv, wv[v], a[v]);
                    }
                }
            }
        }
        // SAFETY: the bias holds 16 values.
        let bias: [__m256; V] =
            std::array::from_fn(|v| unsafe { _mm256_loadu_ps(post.bias.add(LANES * v)) });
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
                let at = r * ld + LANES * v;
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
                        let alpha = _mm256_loadu_ps(post.alpha.add(LANES * v));
                        s = _mm256_fmadd_ps(alpha, _mm256_min_ps(zero, s), _mm256_max_ps(zero, s));
                    }
                    _mm256_storeu_ps(out.add(at), s);
                }
            }
        }
    }
}
