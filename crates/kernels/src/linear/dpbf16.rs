//! bf16 products with AVX512-BF16 (`vdpbf16ps`: pairs of bf16 multiplied and summed into f32
//! lanes), for many rows on CPUs without AMX.
//!
//! The operands are the AMX kernel's: bf16 input rows (converted per call) and the VNNI blocks,
//! whose 16 `u32` lanes per K pair are `vdpbf16ps`'s weight operand as they stand; each input
//! row's pair is broadcast as one `u32`. One micro-kernel call accumulates 12 rows x 32 columns
//! in 24 zmm registers over all of K.

#[cfg(target_arch = "x86_64")]
use {super::bf16_blocks, super::pack::VNNI_COLUMNS, std::arch::x86_64::*, std::mem::transmute};

/// Input rows per micro-kernel call: 24 accumulators, two weight vectors and a broadcast input
/// pair fit the 32 zmm registers.
#[cfg(target_arch = "x86_64")]
const ROWS: usize = 12;

/// The `vdpbf16ps` micro-kernel: 12 rows x 32 columns. Used only where the caller checked the
/// CPU has AVX512-BF16 (`cpu::has_avx512_bf16`).
#[cfg(target_arch = "x86_64")]
pub(super) struct Dots;

#[cfg(target_arch = "x86_64")]
impl bf16_blocks::Blocks for Dots {
    const ROWS: usize = ROWS;

    fn blocks(&self, a: &[u16], b: &[u16], kp: usize, c: &mut [f32]) {
        for (a_block, c_block) in a
            .chunks_exact(ROWS * kp)
            .zip(c.chunks_exact_mut(ROWS * bf16_blocks::COLUMNS))
        {
            // SAFETY: the caller checked AVX512-BF16; `micro` asserts the operands' lengths.
            unsafe { micro(a_block, b, kp, c_block) };
        }
    }
}

/// `c [12][32] = a . b` over all of K: `a` is 12 bf16 input rows of `kp`, `b` two VNNI blocks
/// (32 columns); `c[i * 32 + j]` is output column j of input row i.
///
/// # Safety
/// The CPU has AVX-512 F and AVX512-BF16.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn micro(a: &[u16], b: &[u16], kp: usize, c: &mut [f32]) {
    assert!(a.len() == ROWS * kp && b.len() == 2 * VNNI_COLUMNS * kp);
    assert!(c.len() == ROWS * bf16_blocks::COLUMNS && kp.is_multiple_of(2));
    let mut acc = [[_mm512_setzero_ps(); 2]; ROWS];
    let (ap, bp) = (a.as_ptr(), b.as_ptr());
    for p in 0..kp / 2 {
        // SAFETY: K pair p of each block: 32 values at 32 p (2p + 1 < kp), inside `b`.
        let (b0, b1) = unsafe {
            (
                pairs(_mm512_loadu_si512(bp.add(p * 32).cast())),
                pairs(_mm512_loadu_si512(
                    bp.add(VNNI_COLUMNS * kp + p * 32).cast(),
                )),
            )
        };
        for (r, sums) in acc.iter_mut().enumerate() {
            // SAFETY: values 2p and 2p + 1 of row r, inside `a`; `u16` pairs need not be aligned.
            let pair = unsafe { ap.add(r * kp + 2 * p).cast::<u32>().read_unaligned() };
            let x2 = pairs(_mm512_set1_epi32(pair as i32));
            sums[0] = _mm512_dpbf16_ps(sums[0], x2, b0);
            sums[1] = _mm512_dpbf16_ps(sums[1], x2, b1);
        }
    }
    for (sums, row) in acc.iter().zip(c.chunks_exact_mut(bf16_blocks::COLUMNS)) {
        for (&s, half) in sums.iter().zip(row.chunks_exact_mut(VNNI_COLUMNS)) {
            // SAFETY: 16 f32 of `half`.
            unsafe { _mm512_storeu_ps(half.as_mut_ptr(), s) };
        }
    }
}

/// The 16 `u32` lanes of `v` as 32 bf16 values (each lane a K pair, low half first).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn pairs(v: __m512i) -> __m512bh {
    // SAFETY: both are 64 bytes of plain bits.
    unsafe { transmute::<__m512i, __m512bh>(v) }
}
