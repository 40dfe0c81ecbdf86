//! The AVX-512 pixel kernel over NHWC inputs and block-padded weights.

use super::walk::{self, PixelKernels};
use super::{LANES, Taps};
use crate::lanes::mask;
use core::arch::x86_64::*;

/// Runs the kernel for a group of `group` pixels at horizontal stride `stride`: at stride 2 over
/// four or more blocks the four-block interior kernels, else the shared table (`walk::dispatch`).
///
/// # Safety
/// As [`pixels`] for `N = group`; a group of more than one pixel has whole windows.
pub(super) unsafe fn dispatch(t: &Taps, group: usize, stride: usize) {
    // SAFETY: the caller's guarantees; `interior` needs `t.cols == KW` and the pixel step of
    // `S` pixels, which the match checks.
    unsafe {
        // At stride 2 with four or more blocks, eight pixels run as two halves of four pixels
        // x four blocks: each pixel's channels are read in runs of 256 bytes (measured 1.3 to
        // 2.4x faster; at stride 1 the eight-pixel kernel is as fast or faster).
        let deep = t.lanes[1] - t.lanes[0] >= 4 * LANES;
        let halves = |f: unsafe fn(&Taps)| {
            f(t);
            let second = Taps {
                x: t.x.wrapping_add(4 * t.pixel_step),
                dst: t.dst.wrapping_add(4 * t.channels),
                ..*t
            };
            f(&second);
        };
        match (group, t.cols, stride) {
            (8, 3, 2) if deep => halves(interior::<4, 4, 3, 2>),
            (8, 5, 2) if deep => halves(interior::<4, 4, 5, 2>),
            (4, 3, 2) if deep => interior::<4, 4, 3, 2>(t),
            (4, 5, 2) if deep => interior::<4, 4, 5, 2>(t),
            _ => walk::dispatch::<Avx512>(t, group, stride),
        }
    }
}

/// The AVX-512 kernels.
struct Avx512;

impl PixelKernels for Avx512 {
    unsafe fn interior<const N: usize, const B: usize, const KW: usize, const S: usize>(t: &Taps) {
        // SAFETY: the caller's guarantees.
        unsafe { interior::<N, B, KW, S>(t) }
    }

    unsafe fn pixels<const N: usize, const R: usize>(t: &Taps) {
        // SAFETY: the caller's guarantees.
        unsafe { pixels::<N, R>(t) }
    }
}

/// `N` adjacent output pixels over `KW` tap columns at stride `S` (whole windows when
/// `N > 1`), `B` 16-channel blocks at a time (`N x B` independent sums): each input column of
/// a tap row is loaded once and used by every pixel whose window holds it, the row's weights
/// stay in registers. Channels left over from whole `B`-block steps run one block at a time.
///
/// # Safety
/// As [`pixels`], with `t.cols == KW` and `t.pixel_step == S * t.channels` (any step when
/// `N == 1`).
#[target_feature(enable = "avx512f")]
unsafe fn interior<const N: usize, const B: usize, const KW: usize, const S: usize>(t: &Taps) {
    let [mut ch, end] = t.lanes;
    // SAFETY: the caller's guarantees, for channel runs inside `t.lanes`.
    unsafe {
        while ch + B * LANES <= end {
            interior_blocks::<N, B, KW, S>(t, ch, u16::MAX);
            ch += B * LANES;
        }
        while ch < end {
            interior_blocks::<N, 1, KW, S>(t, ch, mask(end - ch));
            ch += LANES;
        }
    }
}

/// [`interior`] for the `B` blocks from channel `ch`, the last one masked to `last`.
///
/// # Safety
/// As [`interior`]; the `B` blocks from `ch` lie inside the channels (the last up to `last`).
// `b` picks the block's mask, its pointers and its accumulators at once.
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx512f")]
unsafe fn interior_blocks<const N: usize, const B: usize, const KW: usize, const S: usize>(
    t: &Taps,
    ch: usize,
    last: __mmask16,
) {
    let c = t.channels;
    let mask = |b: usize| if b + 1 == B { last } else { u16::MAX };
    let (lo, hi) = t.clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
    let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
    // SAFETY (all loads and stores below): input column `i` (`j S + q`) of tap row `r` is tap
    // `i - S * j` of pixel `j` for some pixel, inside the taps the caller guarantees; input,
    // bias and output accesses are masked to the channels; weights hold whole blocks.
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); B]; N];
        if !t.bias.is_null() {
            let bias: [__m512; B] =
                std::array::from_fn(|b| _mm512_maskz_loadu_ps(mask(b), t.bias.add(ch + b * LANES)));
            acc = [bias; N];
        }
        for r in 0..t.rows {
            for b in 0..B {
                let x_row = t.x.add(r * t.x_row + ch + b * LANES);
                let w_row = t.w.add(r * t.w_row + ch + b * LANES);
                let w: [__m512; KW] =
                    std::array::from_fn(|q| _mm512_loadu_ps(w_row.add(q * t.w_col)));
                if S == 1 {
                    for i in 0..N - 1 + KW {
                        let xv = _mm512_maskz_loadu_ps(mask(b), x_row.add(i * t.x_col));
                        for (q, wq) in w.iter().enumerate() {
                            if i >= q && i - q < N {
                                acc[i - q][b] = _mm512_fmadd_ps(xv, *wq, acc[i - q][b]);
                            }
                        }
                    }
                } else {
                    // Each pixel's taps in turn (the same sums in the same order): at a stride
                    // the shared-column loop above stays rolled, its sums on the stack (seen on
                    // the AVX2 kernels, 2-3x slower).
                    for j in 0..N {
                        for (q, wq) in w.iter().enumerate() {
                            let at = x_row.add((j * S + q) * t.x_col);
                            let xv = _mm512_maskz_loadu_ps(mask(b), at);
                            acc[j][b] = _mm512_fmadd_ps(xv, *wq, acc[j][b]);
                        }
                    }
                }
            }
        }
        for (j, a) in acc.iter().enumerate() {
            for (b, v) in a.iter().enumerate() {
                let sum = _mm512_min_ps(hi, _mm512_max_ps(lo, *v));
                _mm512_mask_storeu_ps(t.dst.add(j * c + ch + b * LANES), mask(b), sum);
            }
        }
    }
}

/// `N` adjacent output pixels, every 16-channel block in turn, `N x R` accumulators per
/// block (pixel `j` sums tap row `r` into its accumulator `r % R`; the `N` pixels share each
/// weight load).
///
/// # Safety
/// AVX-512F must be available; `t` must describe `t.rows` x `t.cols` taps of `t.channels`
/// readable values for each of the `N` pixels (pixel `j` at `j * t.pixel_step`), weights
/// readable for whole 16-lane blocks, `t.channels` writable outputs per pixel (pixel `j` at
/// `j * t.channels`) and `t.channels` bias values unless null.
#[target_feature(enable = "avx512f")]
unsafe fn pixels<const N: usize, const R: usize>(t: &Taps) {
    let c = t.channels;
    let (lo, hi) = t.clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
    let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
    // SAFETY (all loads and stores below): within the taps, weights, bias and outputs the
    // caller guarantees; input, bias and output accesses are masked to the channels left.
    unsafe {
        for block in (t.lanes[0]..t.lanes[1]).step_by(LANES) {
            let mask = mask(t.lanes[1] - block);
            let (x, w) = (t.x.add(block), t.w.add(block));
            let mut acc = [[_mm512_setzero_ps(); R]; N];
            if !t.bias.is_null() {
                let bias = _mm512_maskz_loadu_ps(mask, t.bias.add(block));
                acc.iter_mut().for_each(|a| a[0] = bias);
            }
            // Tap row `r` into accumulator `part` of every pixel.
            let mut tap_row = |r: usize, part: usize| {
                let x_row = x.add(r * t.x_row);
                let w_row = w.add(r * t.w_row);
                for q in 0..t.cols {
                    let wv = _mm512_loadu_ps(w_row.add(q * t.w_col));
                    for (j, a) in acc.iter_mut().enumerate() {
                        let xv =
                            _mm512_maskz_loadu_ps(mask, x_row.add(q * t.x_col + j * t.pixel_step));
                        a[part] = _mm512_fmadd_ps(xv, wv, a[part]);
                    }
                }
            };
            // Whole rounds of R rows (a constant `part`, so the accumulators stay in
            // registers), then the leftover rows.
            let whole = t.rows / R * R;
            for r in (0..whole).step_by(R) {
                for part in 0..R {
                    tap_row(r + part, part);
                }
            }
            for r in whole..t.rows {
                tap_row(r, 0);
            }
            for (j, a) in acc.iter().enumerate() {
                let sum = a[1..].iter().fold(a[0], |s, v| _mm512_add_ps(s, *v));
                // max/min with the sum second keep a NaN sum NaN.
                let sum = _mm512_min_ps(hi, _mm512_max_ps(lo, sum));
                _mm512_mask_storeu_ps(t.dst.add(j * c + block), mask, sum);
            }
        }
    }
}
