//! The many-row bf16 driver the AMX and AVX512-BF16 kernels share: the input rows converted to
//! bf16 once per call, rectangles of (row block, 32-column block) pairs split over rayon tasks,
//! each block's f32 sums stored through bias and epilogue.

#[cfg(target_arch = "x86_64")]
use {
    super::pack::{Vnni, bf16_row, pad_rows},
    super::{Epilogue, OutRows},
    rayon::prelude::*,
};

/// Output columns per block (two VNNI blocks; N is padded to it).
pub(super) const COLUMNS: usize = 32;

/// Rows of one task's rectangle at most (its bf16 input rows stay in L2 across its column
/// blocks).
#[cfg(target_arch = "x86_64")]
const TASK_ROWS: usize = 128;

/// Column blocks of one task's rectangle at most.
#[cfg(target_arch = "x86_64")]
const TASK_BLOCKS: usize = 8;

/// A many-row bf16 micro-kernel over whole blocks of [`Blocks::ROWS`] input rows.
#[cfg(target_arch = "x86_64")]
pub(super) trait Blocks: Sync {
    /// Input rows per micro-kernel call.
    const ROWS: usize;

    /// Fills `c` (`[a.len() / kp][32]`, row-major) with the sums of the bf16 rows `a` (whole
    /// blocks of [`Blocks::ROWS`] rows of `kp` values) against `b`, one 32-column block of VNNI
    /// weights.
    fn blocks(&self, a: &[u16], b: &[u16], kp: usize, c: &mut [f32]);
}

/// `out = epilogue(x W + b)` with the inputs rounded to bf16, on `kernel`.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
pub(super) fn forward<B: Blocks>(
    kernel: &B,
    w: &Vnni,
    [k, n]: [usize; 2],
    x: &[f32],
    m: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    epilogue: Epilogue,
) {
    let a = pad_rows(x, m, k, w.k_pad, padded_rows::<B>(m), bf16_row);
    let out = OutRows::new(out, m, n);
    forward_rows(kernel, w, n, &a, m, &out, bias, epilogue);
}

/// Rows of `m` rounded up to whole micro-kernel blocks.
#[cfg(target_arch = "x86_64")]
pub(super) fn padded_rows<B: Blocks>(m: usize) -> usize {
    m.div_ceil(B::ROWS) * B::ROWS
}

/// `out = epilogue(a W + b)` over bf16 input rows `a` ([`padded_rows`] of `m`, `w.k_pad` each),
/// on `kernel`; `out`'s rows are f32, or bf16 bits rounded after the epilogue.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
pub(super) fn forward_rows<B: Blocks, T: avx512::Lanes>(
    kernel: &B,
    w: &Vnni,
    n: usize,
    a: &[u16],
    m: usize,
    out: &OutRows<T>,
    bias: Option<&[f32]>,
    epilogue: Epilogue,
) {
    let row_block = B::ROWS;
    let kp = w.k_pad;
    let m_blocks = m.div_ceil(row_block);
    let n_blocks = n.div_ceil(COLUMNS);
    assert!(a.len() == m_blocks * row_block * kp && out.rows >= m && out.n >= n);

    // Rectangles of up to TASK_ROWS rows x TASK_BLOCKS column blocks, split until every thread
    // has several.
    let (mut mc, mut nc) = (
        m_blocks.min((TASK_ROWS / row_block).max(1)),
        n_blocks.min(TASK_BLOCKS),
    );
    let want = rayon::current_num_threads() * 4;
    while m_blocks.div_ceil(mc) * n_blocks.div_ceil(nc) < want && (mc > 1 || nc > 1) {
        if nc >= mc {
            nc = nc.div_ceil(2)
        } else {
            mc = mc.div_ceil(2)
        }
    }
    let (m_tasks, n_tasks) = (m_blocks.div_ceil(mc), n_blocks.div_ceil(nc));
    let run = |task: usize| {
        let (mt, nt) = (task / n_tasks, task % n_tasks);
        let mbs = mt * mc..((mt + 1) * mc).min(m_blocks);
        let (i0, rows) = (mbs.start * row_block, mbs.len() * row_block);
        let a_rows = &a[i0 * kp..(i0 + rows) * kp];
        let mut c = vec![0.0f32; rows * COLUMNS];
        for nb in nt * nc..((nt + 1) * nc).min(n_blocks) {
            let j0 = nb * COLUMNS;
            let cols = (n - j0).min(COLUMNS);
            kernel.blocks(a_rows, w.blocks(nb * 2, 2), kp, &mut c);
            let valid = rows.min(m - i0);
            // SAFETY: the Blocks kernels run only where the CPU has AVX-512F (AMX and
            // AVX512-BF16 both need it); tasks own disjoint rectangles of (row, column) blocks,
            // and `OutRows::block` asserts this one lies in `out`.
            unsafe {
                let block = out.block(i0, valid, j0, cols);
                avx512::store(
                    &c,
                    block,
                    out.n,
                    [valid, cols],
                    bias.map(|b| &b[j0..]),
                    epilogue,
                );
            }
        }
    };
    (0..m_tasks * n_tasks).into_par_iter().for_each(run);
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! The block store: bias, epilogue and the write to the output in one pass, 16 columns a step.

    use super::{COLUMNS, Epilogue};
    use crate::activation::avx512::gelu16;
    use crate::linear::pack::avx512::bf16_lanes;
    use core::arch::x86_64::*;

    /// An output element the store writes 16 lanes of: f32, or bf16 bits (rounded).
    pub(in crate::linear) trait Lanes: Copy + Send {
        /// The lanes of `mask` (a prefix) from `p`, as f32 (zero elsewhere).
        ///
        /// # Safety
        /// AVX-512 F; `p` readable for the mask's lanes.
        unsafe fn load(p: *const Self, mask: __mmask16) -> __m512;

        /// Writes the lanes of `mask` (a prefix) of `v` to `p`.
        ///
        /// # Safety
        /// AVX-512 F; `p` writable for the mask's lanes.
        unsafe fn put(p: *mut Self, mask: __mmask16, v: __m512);
    }

    impl Lanes for f32 {
        #[inline]
        unsafe fn load(p: *const f32, mask: __mmask16) -> __m512 {
            // SAFETY: the caller's guarantee.
            unsafe { _mm512_maskz_loadu_ps(mask, p) }
        }

        #[inline]
        unsafe fn put(p: *mut f32, mask: __mmask16, v: __m512) {
            // SAFETY: the caller's guarantee.
            unsafe { _mm512_mask_storeu_ps(p, mask, v) }
        }
    }

    impl Lanes for u16 {
        #[inline]
        unsafe fn load(p: *const u16, mask: __mmask16) -> __m512 {
            let mut lanes = [0u16; 16];
            // SAFETY: the caller's guarantee for the mask's lanes; a 16-lane array.
            unsafe {
                std::ptr::copy_nonoverlapping(p, lanes.as_mut_ptr(), mask.count_ones() as usize);
                let wide = _mm512_cvtepu16_epi32(_mm256_loadu_si256(lanes.as_ptr().cast()));
                _mm512_castsi512_ps(_mm512_slli_epi32::<16>(wide))
            }
        }

        #[inline]
        unsafe fn put(p: *mut u16, mask: __mmask16, v: __m512) {
            // SAFETY: AVX-512 F (the caller's guarantee); `p` writable for the mask's lanes, and
            // the array for 16.
            unsafe {
                let bits = bf16_lanes(v);
                if mask == u16::MAX {
                    _mm256_storeu_si256(p.cast(), bits);
                } else {
                    let mut lanes = [0u16; 16];
                    _mm256_storeu_si256(lanes.as_mut_ptr().cast(), bits);
                    std::ptr::copy_nonoverlapping(lanes.as_ptr(), p, mask.count_ones() as usize);
                }
            }
        }
    }

    /// `out[r][j] (=|+=) epilogue(c[r][j] + bias[j])` for `r < rows`, `j < cols` (`c`'s rows are
    /// [`COLUMNS`] long, `out`'s `stride`).
    ///
    /// # Safety
    /// AVX-512F must be available; `out` must point at `rows` rows of `cols` writable values at
    /// stride `stride` that nothing else accesses; `bias`, when given, holds `cols` values or more.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn store<T: Lanes>(
        c: &[f32],
        out: *mut T,
        stride: usize,
        [rows, cols]: [usize; 2],
        bias: Option<&[f32]>,
        epilogue: Epilogue,
    ) {
        assert!(
            cols <= COLUMNS && c.len() >= rows * COLUMNS,
            "bf16 block store"
        );
        let masks = [
            crate::lanes::mask(cols),
            crate::lanes::mask(cols.saturating_sub(16)),
        ];
        let mut bias_lanes = [_mm512_setzero_ps(); 2];
        if let Some(b) = bias {
            for (half, lanes) in bias_lanes.iter_mut().enumerate() {
                if masks[half] != 0 {
                    // SAFETY: masked to the bias's first `cols` values.
                    *lanes =
                        unsafe { _mm512_maskz_loadu_ps(masks[half], b.as_ptr().add(half * 16)) };
                }
            }
        }
        let (lo, hi) = match epilogue {
            Epilogue::Relu => (0.0, f32::INFINITY),
            Epilogue::Clamp { min, max } => (min, max),
            _ => (f32::NEG_INFINITY, f32::INFINITY),
        };
        let (lo, hi) = (_mm512_set1_ps(lo), _mm512_set1_ps(hi));
        for r in 0..rows {
            for half in 0..2 {
                let mask = masks[half];
                if mask == 0 {
                    continue;
                }
                // SAFETY: masked to the `cols` columns of row `r` of the caller's block; `c`'s
                // row holds COLUMNS values.
                unsafe {
                    let at = out.add(r * stride + half * 16);
                    let sums = _mm512_loadu_ps(c.as_ptr().add(r * COLUMNS + half * 16));
                    let v = _mm512_add_ps(sums, bias_lanes[half]);
                    let v = match epilogue {
                        Epilogue::None => v,
                        // The value second: NaN stays NaN.
                        Epilogue::Relu | Epilogue::Clamp { .. } => {
                            _mm512_min_ps(hi, _mm512_max_ps(lo, v))
                        }
                        Epilogue::Gelu => gelu16(v),
                        Epilogue::Accumulate => _mm512_add_ps(T::load(at, mask), v),
                    };
                    T::put(at, mask, v);
                }
            }
        }
    }
}
