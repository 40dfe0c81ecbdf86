//! The AVX2 + FMA pixel kernels over NHWC inputs and block-padded weights: the AVX-512 kernels'
//! walk on 8-channel blocks, with as many pixels x blocks as 16 registers hold beside a tap row's
//! weights.

use super::Taps;
use super::walk::PixelKernels;
use core::arch::x86_64::*;

/// Channels per vector.
const LANES: usize = 8;

/// The AVX2 + FMA kernels.
pub(super) struct Avx2;

impl PixelKernels for Avx2 {
    unsafe fn interior<const N: usize, const B: usize, const KW: usize, const S: usize>(t: &Taps) {
        // SAFETY: the caller's guarantees.
        unsafe { interior::<N, B, KW, S>(t) }
    }

    unsafe fn pixels<const N: usize, const R: usize>(t: &Taps) {
        // SAFETY: the caller's guarantees.
        unsafe { pixels::<N, R>(t) }
    }
}

/// The mask of the first `lanes` lanes of an 8-lane vector (all of them for `lanes >= 8`).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn mask(lanes: usize) -> __m256i {
    let lanes = lanes.min(LANES) as i32;
    _mm256_cmpgt_epi32(
        _mm256_set1_epi32(lanes),
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
    )
}

/// `N` adjacent output pixels over `KW` tap columns at stride `S` (whole windows when
/// `N > 1`), `B` 8-channel blocks at a time (`N x B` independent sums): each input column of a
/// tap row is loaded once and used by every pixel whose window holds it, the row's weights stay
/// in registers. Channels left over from whole `B`-block steps run one block at a time.
///
/// # Safety
/// As [`pixels`], with `t.cols == KW` and `t.pixel_step == S * t.channels` (any step when
/// `N == 1`).
#[target_feature(enable = "avx2,fma")]
unsafe fn interior<const N: usize, const B: usize, const KW: usize, const S: usize>(t: &Taps) {
    let [mut ch, end] = t.lanes;
    // SAFETY: the caller's guarantees, for channel runs inside `t.lanes`.
    unsafe {
        while ch + B * LANES <= end {
            interior_blocks::<N, B, KW, S, false>(t, ch, mask(LANES));
            ch += B * LANES;
        }
        while ch < end {
            interior_blocks::<N, 1, KW, S, true>(t, ch, mask(end - ch));
            ch += LANES;
        }
    }
}

/// [`interior`] for the `B` blocks from channel `ch`; when `MASKED`, one block whose channels
/// `mask` covers (whole blocks load and store unmasked, keeping every register for sums and
/// weights).
///
/// # Safety
/// As [`interior`]; the `B` blocks from `ch` lie inside the channels (up to `mask` when
/// `MASKED`).
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "avx2,fma")]
unsafe fn interior_blocks<
    const N: usize,
    const B: usize,
    const KW: usize,
    const S: usize,
    const MASKED: bool,
>(
    t: &Taps,
    ch: usize,
    mask: __m256i,
) {
    let c = t.channels;
    // SAFETY (for both): the caller's accesses, masked to the channels when MASKED.
    let load = |p: *const f32| unsafe {
        if MASKED {
            _mm256_maskload_ps(p, mask)
        } else {
            _mm256_loadu_ps(p)
        }
    };
    let store = |p: *mut f32, v: __m256| unsafe {
        if MASKED {
            _mm256_maskstore_ps(p, mask, v)
        } else {
            _mm256_storeu_ps(p, v)
        }
    };
    let (lo, hi) = t.clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
    let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
    // SAFETY (all loads and stores below): input column `i` (`j S + q`) of tap row `r` is tap
    // `i - S * j` of pixel `j` for some pixel, inside the taps the caller guarantees; input,
    // bias and output accesses are masked to the channels; weights hold whole 16-lane blocks.
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); B]; N];
        if !t.bias.is_null() {
            let bias: [__m256; B] = std::array::from_fn(|b| load(t.bias.add(ch + b * LANES)));
            acc = [bias; N];
        }
        for r in 0..t.rows {
            for b in 0..B {
                let x_row = t.x.add(r * t.x_row + ch + b * LANES);
                let w_row = t.w.add(r * t.w_row + ch + b * LANES);
                let w: [__m256; KW] =
                    std::array::from_fn(|q| _mm256_loadu_ps(w_row.add(q * t.w_col)));
                if S == 1 {
                    for i in 0..N - 1 + KW {
                        let xv = load(x_row.add(i * t.x_col));
                        for (q, wq) in w.iter().enumerate() {
                            if i >= q && i - q < N {
                                acc[i - q][b] = _mm256_fmadd_ps(xv, *wq, acc[i - q][b]);
                            }
                        }
                    }
                } else {
                    // Each pixel's taps in turn (the same sums in the same order): at a stride
                    // the shared-column loop above stays rolled, its sums on the stack.
                    for j in 0..N {
                        for (q, wq) in w.iter().enumerate() {
                            let xv = load(x_row.add((j * S + q) * t.x_col));
                            acc[j][b] = _mm256_fmadd_ps(xv, *wq, acc[j][b]);
                        }
                    }
                }
            }
        }
        for (j, a) in acc.iter().enumerate() {
            for (b, v) in a.iter().enumerate() {
                // max/min with the sum second keep a NaN sum NaN.
                let sum = _mm256_min_ps(hi, _mm256_max_ps(lo, *v));
                store(t.dst.add(j * c + ch + b * LANES), sum);
            }
        }
    }
}

/// `N` adjacent output pixels, every 8-channel block in turn, `N x R` accumulators per block
/// (pixel `j` sums tap row `r` into its accumulator `r % R`; the `N` pixels share each weight
/// load).
///
/// # Safety
/// AVX2 and FMA must be available; `t` must describe `t.rows` x `t.cols` taps of `t.channels`
/// readable values for each of the `N` pixels (pixel `j` at `j * t.pixel_step`), weights
/// readable for whole 16-lane blocks, `t.channels` writable outputs per pixel (pixel `j` at
/// `j * t.channels`) and `t.channels` bias values unless null.
#[target_feature(enable = "avx2,fma")]
unsafe fn pixels<const N: usize, const R: usize>(t: &Taps) {
    let c = t.channels;
    let (lo, hi) = t.clamp.unwrap_or((f32::NEG_INFINITY, f32::INFINITY));
    let (lo, hi) = (_mm256_set1_ps(lo), _mm256_set1_ps(hi));
    // SAFETY (all loads and stores below): within the taps, weights, bias and outputs the
    // caller guarantees; input, bias and output accesses are masked to the channels left.
    unsafe {
        for block in (t.lanes[0]..t.lanes[1]).step_by(LANES) {
            let mask = mask(t.lanes[1] - block);
            let (x, w) = (t.x.add(block), t.w.add(block));
            let mut acc = [[_mm256_setzero_ps(); R]; N];
            if !t.bias.is_null() {
                let bias = _mm256_maskload_ps(t.bias.add(block), mask);
                acc.iter_mut().for_each(|a| a[0] = bias);
            }
            // Whole rounds of R rows (a constant `part`, so the accumulators stay in
            // registers), then the leftover rows.
            let whole = t.rows / R * R;
            for r in (0..whole).step_by(R) {
                for part in 0..R {
                    tap_row(t, x, w, r + part, part, mask, &mut acc);
                }
            }
            for r in whole..t.rows {
                tap_row(t, x, w, r, 0, mask, &mut acc);
            }
            for (j, a) in acc.iter().enumerate() {
                let sum = a[1..].iter().fold(a[0], |s, v| _mm256_add_ps(s, *v));
                // max/min with the sum second keep a NaN sum NaN.
                let sum = _mm256_min_ps(hi, _mm256_max_ps(lo, sum));
                _mm256_maskstore_ps(t.dst.add(j * c + block), mask, sum);
            }
        }
    }
}

/// Tap row `r` of one channel block (`x`, `w` at the block's first channel) into accumulator
/// `part` of every pixel of [`pixels`].
///
/// # Safety
/// As [`pixels`], for a tap row `r < t.rows` and the block `mask` covers.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn tap_row<const N: usize, const R: usize>(
    t: &Taps,
    x: *const f32,
    w: *const f32,
    r: usize,
    part: usize,
    mask: __m256i,
    acc: &mut [[__m256; R]; N],
) {
    // SAFETY: the caller's guarantees.
    unsafe {
        let x_row = x.add(r * t.x_row);
        let w_row = w.add(r * t.w_row);
        for q in 0..t.cols {
            let wv = _mm256_loadu_ps(w_row.add(q * t.w_col));
            for (j, a) in acc.iter_mut().enumerate() {
                let xv = _mm256_maskload_ps(x_row.add(q * t.x_col + j * t.pixel_step), mask);
                a[part] = _mm256_fmadd_ps(xv, wv, a[part]);
            }
        }
    }
}
