//! A register-blocked AVX-512 f32 kernel for many rows of small layers (the 1x1 convolutions of
//! mobile networks): `W [K, N]` packed once in panels of 32 columns; each microkernel call keeps
//! up to 8 rows x 32 columns (16 rows x 16 for layers of at most 16 outputs) of sums in registers
//! over the whole K, then applies bias, epilogue and fused work before the single store. Small
//! calls run on the calling thread only (rayon and `gemm` dispatch cost more than the work at
//! these sizes).

use rayon::prelude::*;

pub(crate) use super::pack::Panels;
use super::{Epilogue, Fused};

/// Columns per packed panel (two AVX-512 vectors).
pub(super) const PANEL: usize = 32;

/// Rows per microkernel call.
#[cfg(target_arch = "x86_64")]
const ROWS: usize = 8;

/// Layers of at most this many outputs run one vector per row ...
#[cfg(target_arch = "x86_64")]
const NARROW_MAX_N: usize = 16;

/// ... with this many rows per microkernel call.
#[cfg(target_arch = "x86_64")]
const NARROW_ROWS: usize = 16;

/// Multiply-adds below which a call runs on the calling thread only (as every call does on a
/// one-thread pool).
const PARALLEL_MIN_MACS: usize = 1 << 22;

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
        let input = InputRows {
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
pub(crate) struct InputRows<'a> {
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
    input: InputRows,
    out: &mut [f32],
    epilogue: Epilogue,
    fused: Fused,
) {
    // GELU runs as a pass after the tiles, so the fused work must follow it there.
    let in_tile = epilogue != Epilogue::Gelu;
    let rows = out.len() / n;
    // A layer of at most 16 outputs runs one vector per row, 16 rows a tile while they last.
    let narrow = n <= NARROW_MAX_N;
    let mut r0 = 0;
    while r0 < rows {
        let r = if narrow && rows - r0 >= NARROW_ROWS {
            NARROW_ROWS
        } else {
            (rows - r0).min(ROWS)
        };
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
        let x = InputRows {
            base: input.base.wrapping_add(r0 * input.step),
            ..input
        };
        let tile = avx512::Tile {
            p,
            k,
            n,
            x,
            epilogue,
            post,
        };
        for panel in 0..n.div_ceil(PANEL) {
            // SAFETY: AVX-512F is present and the `r` rows of `x` are readable (the caller's
            // guarantees); `os` holds `r` rows of `n`, the panel `k * 32` values and the bias 32
            // from `panel * 32`; the residual (if any) `r` rows of `n` and the slopes `n` values.
            unsafe {
                match (x.offsets.is_some(), narrow) {
                    (true, false) => tile.rows::<2, true>(r, os, panel),
                    (false, false) => tile.rows::<2, false>(r, os, panel),
                    (true, true) => tile.rows::<1, true>(r, os, panel),
                    (false, true) => tile.rows::<1, false>(r, os, panel),
                }
            }
        }
        if !in_tile {
            crate::activation::gelu_inplace(os);
            super::finish::rows(os, n, r0, None, Epilogue::None, fused);
        }
        r0 += r;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The 8 x 32 (and 16 x 16) microkernels.

    use super::{Epilogue, InputRows, PANEL, Panels};
    use core::arch::x86_64::*;

    /// The fused work of one tile: its residual rows (`R x n`, from column 0) and the PReLU
    /// slopes (`n`), each null when absent.
    #[derive(Clone, Copy)]
    pub(super) struct Post {
        pub(super) residual: *const f32,
        pub(super) alpha: *const f32,
    }

    /// One row block's product over a panel: the layer, the rows it reads, the epilogue and the
    /// fused work.
    pub(super) struct Tile<'a> {
        pub(super) p: &'a Panels,
        pub(super) k: usize,
        pub(super) n: usize,
        pub(super) x: InputRows<'a>,
        pub(super) epilogue: Epilogue,
        pub(super) post: Post,
    }

    impl Tile<'_> {
        /// [`Tile::run`] for `r` rows: 1 to 8, or 16 with one vector per row.
        ///
        /// # Safety
        /// As [`Tile::run`] with `R = r`.
        pub(super) unsafe fn rows<const V: usize, const TABLE: bool>(
            &self,
            r: usize,
            out: &mut [f32],
            panel: usize,
        ) {
            // SAFETY: the caller's guarantees, for `R = r`.
            unsafe {
                match r {
                    16 if V == 1 => self.run::<16, 1, TABLE>(out, panel),
                    8 => self.run::<8, V, TABLE>(out, panel),
                    7 => self.run::<7, V, TABLE>(out, panel),
                    6 => self.run::<6, V, TABLE>(out, panel),
                    5 => self.run::<5, V, TABLE>(out, panel),
                    4 => self.run::<4, V, TABLE>(out, panel),
                    3 => self.run::<3, V, TABLE>(out, panel),
                    2 => self.run::<2, V, TABLE>(out, panel),
                    _ => self.run::<1, V, TABLE>(out, panel),
                }
            }
        }

        /// `R` rows x panel `panel` of `out`: `V` vectors of 16 columns (the last masked to
        /// `n`; one vector when the layer has at most 16 outputs), the input rows read through
        /// `x` (its table of offsets when `TABLE`).
        ///
        /// # Safety
        /// AVX-512F must be available; `x` places `R` readable rows of `k` values (its table
        /// holding `k` offsets when `TABLE`), `out` holds `R` rows of `n`, `panel` is below
        /// `ceil(n / 32)` and `V * 16` covers the panel's columns; `post`'s pointers are null or
        /// hold `R` rows of `n` (residual) and `n` values (slopes).
        #[target_feature(enable = "avx512f")]
        unsafe fn run<const R: usize, const V: usize, const TABLE: bool>(
            &self,
            out: &mut [f32],
            panel: usize,
        ) {
            let (p, k, n, x, post) = (self.p, self.k, self.n, self.x, self.post);
            let j0 = panel * PANEL;
            let width = (n - j0).min(PANEL);
            let mask: [__mmask16; V] =
                std::array::from_fn(|v| crate::lanes::mask(width.saturating_sub(16 * v)));
            let w = p.data[panel * k * PANEL..(panel + 1) * k * PANEL].as_ptr();
            let table = x.offsets.unwrap_or(&[]);
            // SAFETY: every load is inside the panel (`k * 32`), the rows `x` places, the
            // padded bias (`j0 + 32 <= bias.len()`) or, masked to `width`, the rows of `out`,
            // the residual and the slopes (an address past them is never touched: masked).
            unsafe {
                let mut acc = [[_mm512_setzero_ps(); V]; R];
                for kk in 0..k {
                    let wv: [__m512; V] =
                        std::array::from_fn(|v| _mm512_loadu_ps(w.add(kk * PANEL + 16 * v)));
                    let at = x
                        .base
                        .add(if TABLE { *table.get_unchecked(kk) } else { kk });
                    for (r, a) in acc.iter_mut().enumerate() {
                        let xv = _mm512_set1_ps(*at.add(r * x.step));
                        for v in 0..V {
                            a[v] = _mm512_fmadd_ps(xv, wv[v], a[v]);
                        }
                    }
                }
                let bias: [__m512; V] =
                    std::array::from_fn(|v| _mm512_loadu_ps(p.bias.as_ptr().add(j0 + 16 * v)));
                let (lo, hi) = match self.epilogue {
                    Epilogue::Relu => (0.0, f32::INFINITY),
                    Epilogue::Clamp { min, max } => (min, max),
                    _ => (f32::NEG_INFINITY, f32::INFINITY),
                };
                let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
                let clamp = matches!(self.epilogue, Epilogue::Relu | Epilogue::Clamp { .. });
                let alpha: [__m512; V] = std::array::from_fn(|v| {
                    if post.alpha.is_null() {
                        _mm512_setzero_ps()
                    } else {
                        _mm512_maskz_loadu_ps(mask[v], post.alpha.wrapping_add(j0 + 16 * v))
                    }
                });
                let zero = _mm512_setzero_ps();
                let o = out.as_mut_ptr();
                for (r, a) in acc.iter().enumerate() {
                    for v in 0..V {
                        let mut s = _mm512_add_ps(a[v], bias[v]);
                        let dst = o.wrapping_add(r * n + j0 + 16 * v);
                        if clamp {
                            // The sum second: a NaN sum stays NaN.
                            s = _mm512_min_ps(hi, _mm512_max_ps(lo, s));
                        }
                        if self.epilogue == Epilogue::Accumulate {
                            s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(mask[v], dst));
                        }
                        if !post.residual.is_null() {
                            let res = post.residual.wrapping_add(r * n + j0 + 16 * v);
                            s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(mask[v], res));
                        }
                        if !post.alpha.is_null() {
                            // max(s, 0) + alpha min(s, 0), the sum second again.
                            s = _mm512_fmadd_ps(
                                alpha[v],
                                _mm512_min_ps(zero, s),
                                _mm512_max_ps(zero, s),
                            );
                        }
                        _mm512_mask_storeu_ps(dst, mask[v], s);
                    }
                }
            }
        }
    }
}
