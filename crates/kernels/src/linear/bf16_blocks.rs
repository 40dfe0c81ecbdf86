//! The many-row bf16 driver the AMX and AVX512-BF16 kernels share: the input rows converted to
//! bf16 once per call, rectangles of (row block, 32-column block) pairs split over rayon tasks,
//! each block's f32 sums stored through bias and epilogue.

#[cfg(target_arch = "x86_64")]
use {
    super::pack::{Vnni, bf16_bits, pad_rows},
    super::{Epilogue, OutRows, store},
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
    let row_block = B::ROWS;
    let kp = w.k_pad;
    let m_blocks = m.div_ceil(row_block);
    let n_blocks = n.div_ceil(COLUMNS);
    let a = pad_rows(x, m, k, kp, m_blocks * row_block, bf16_bits);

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
    let out = OutRows::new(out, m, n);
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
            for (i, c_row) in c.chunks_exact_mut(COLUMNS).take(m - i0).enumerate() {
                // SAFETY: tasks own disjoint rectangles of (row, column) blocks.
                let out_row = unsafe { out.segment(i0 + i, j0, cols) };
                store(
                    out_row,
                    &mut c_row[..cols],
                    bias.map(|b| &b[j0..j0 + cols]),
                    epilogue,
                );
            }
        }
    };
    (0..m_tasks * n_tasks).into_par_iter().for_each(run);
}
