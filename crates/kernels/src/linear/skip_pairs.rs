//! The one-row zero-skipping GEMV over bf16 `W [K, N]`, kept beside the VNNI blocks by a bf16
//! layer of [`super::Rows::FewSparse`] on a CPU with bf16 units: each nonzero input scales its
//! weight row into the sums, so the weight rows of zero inputs are never read (about half of a
//! head's second layer after its ReLU). Its sums are the VNNI GEMV's bit for bit — per column, the
//! even and the odd inputs in two chains of fused multiply-adds in input order, added at the end
//! (a skipped term would add a zero) — so a stream's result is the same alone as batched with
//! others through the GEMV.

use super::Epilogue;
use super::gemv;

/// Output columns per unit of work (one 16-lane vector).
const COLUMNS: usize = 16;

/// Nonzero inputs ahead whose weight-row segment a task prefetches, a line per line it reads:
/// each segment is a short stream that starts anywhere, which the hardware prefetcher alone
/// leaves waiting on memory (a 5120 x 5120 head layer at half its inputs zero, on a 2-core Zen 5:
/// 0.9 of the dense GEMV's time without it, 0.6 at 2 ahead, 0.6-0.8 at 1, 4 or 8).
const PREFETCH_ROWS: usize = 2;

/// `out = epilogue(x W + b)` for `m` rows of `x [m, k]` over bf16 `w [k, n]` (row-major bits),
/// one row at a time (each reads the weight rows of its own nonzero inputs).
///
/// # Safety
/// AVX-512 F must be available.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn forward(
    w: &[u16],
    [k, n]: [usize; 2],
    x: &[f32],
    m: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    epilogue: Epilogue,
) {
    assert!(w.len() == k * n && x.len() == m * k && out.len() == m * n);
    if n == 0 {
        return;
    }
    // One column range per thread: each weight row's segment as long a stream as can be.
    let unit = n
        .div_ceil(rayon::current_num_threads())
        .next_multiple_of(COLUMNS);
    for (r, out) in out.chunks_exact_mut(n).enumerate() {
        let x = &x[r * k..][..k];
        let nonzero: Vec<usize> = (0..k).filter(|&kk| x[kk] != 0.0).collect();
        let macs = nonzero.len() * n;
        gemv::forward(n, 1, macs, unit, out, bias, epilogue, |j0, width, acc| {
            let cols = width.min(n - j0);
            // SAFETY: AVX-512 F (the caller's guarantee); columns j0 .. j0 + cols lie in every
            // weight row and in `acc`.
            unsafe { avx512::sums(w, n, x, &nonzero, j0, &mut acc[..cols]) }
        });
    }
}

mod avx512 {
    //! The sums, 16 columns a step, the even and odd chains in memory (L1) across the rows.

    use super::{COLUMNS, PREFETCH_ROWS};
    use core::arch::x86_64::*;

    /// `acc [cols] = sum over even kk of x[kk] w[kk][j0 ..] + sum over odd kk of the same`, each
    /// sum a chain of fused multiply-adds over the `nonzero` inputs in order.
    ///
    /// # Safety
    /// AVX-512 F; `w` holds rows of `n` values for every `nonzero` input, columns
    /// `j0 .. j0 + acc.len()` within them; `acc` zero.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn sums(
        w: &[u16],
        n: usize,
        x: &[f32],
        nonzero: &[usize],
        j0: usize,
        acc: &mut [f32],
    ) {
        let cols = acc.len();
        let mut odd = vec![0.0f32; cols];
        let full = cols / COLUMNS * COLUMNS;
        for (i, &kk) in nonzero.iter().enumerate() {
            // The segment PREFETCH_ROWS inputs ahead, a line per 32 columns of this one.
            let ahead = nonzero
                .get(i + PREFETCH_ROWS)
                .map(|&a| w[a * n + j0..][..cols].as_ptr());
            let sums = if kk % 2 == 0 {
                &mut acc[..]
            } else {
                &mut odd[..]
            };
            let row = &w[kk * n + j0..][..cols];
            let xv = _mm512_set1_ps(x[kk]);
            for c in (0..full).step_by(COLUMNS) {
                // SAFETY: columns c .. c + 16 lie in the row segment, in `sums` and in the
                // segment ahead.
                unsafe {
                    if let Some(p) = ahead.filter(|_| c % 32 == 0) {
                        _mm_prefetch::<_MM_HINT_T0>(p.add(c).cast());
                    }
                    let bits = _mm256_loadu_si256(row.as_ptr().add(c).cast());
                    add(xv, bits, sums.as_mut_ptr().add(c));
                }
            }
            if full < cols {
                let mut tail = [0u16; COLUMNS];
                tail[..cols - full].copy_from_slice(&row[full..]);
                let mut lanes = [0.0f32; COLUMNS];
                lanes[..cols - full].copy_from_slice(&sums[full..]);
                // SAFETY: 16-value arrays.
                unsafe {
                    add(
                        xv,
                        _mm256_loadu_si256(tail.as_ptr().cast()),
                        lanes.as_mut_ptr(),
                    )
                };
                sums[full..].copy_from_slice(&lanes[..cols - full]);
            }
        }
        for (e, o) in acc.iter_mut().zip(&odd) {
            *e += o;
        }
    }

    /// `sums[0 .. 16] = x * bf16(bits) + sums[0 .. 16]`, fused.
    ///
    /// # Safety
    /// AVX-512 F; `sums` readable and writable for 16 values.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn add(x: __m512, bits: __m256i, sums: *mut f32) {
        let w = _mm512_castsi512_ps(_mm512_slli_epi32::<16>(_mm512_cvtepu16_epi32(bits)));
        // SAFETY: the caller's guarantee.
        unsafe { _mm512_storeu_ps(sums, _mm512_fmadd_ps(x, w, _mm512_loadu_ps(sums))) };
    }
}
