//! bf16 products on Intel AMX tiles (`tdpbf16ps`, f32 accumulation), for many rows.
//!
//! The input rows are converted to bf16 per call (the A operand, 16 rows x 32 K per tile); the
//! weights are packed once in VNNI blocks (the B operand, 32 K x 16 columns per tile, see `pack`).
//! One micro-kernel call accumulates a 32 x 32 block of C in four tiles over all of K.

#[cfg(target_arch = "x86_64")]
use super::bf16_blocks;

/// K values per tile step (one tile row of bf16 holds 32).
pub(super) const K_STEP: usize = 32;

/// Output columns and input rows per micro-kernel call (two tiles of 16 each way).
pub(super) const BLOCK: usize = super::bf16_blocks::COLUMNS;

/// Rows (of A) and columns (of B) per tile.
#[cfg(target_arch = "x86_64")]
const TILE: usize = 16;

/// The AMX micro-kernel: 32 rows x 32 columns in four tiles. Used only where the caller checked
/// AMX is usable (`cpu::has_amx`).
#[cfg(target_arch = "x86_64")]
pub(super) struct Tiles;

#[cfg(target_arch = "x86_64")]
impl bf16_blocks::Blocks for Tiles {
    const ROWS: usize = BLOCK;

    fn blocks(&self, a: &[u16], b: &[u16], kp: usize, c: &mut [f32]) {
        // Tiles are configured, used and released with no other code in between (so a rayon
        // task stolen by this thread elsewhere can never see or release them).
        // SAFETY: AMX is usable (caller); the config is a valid palette-1 configuration.
        unsafe { TileConfig::new().load() };
        for (a_block, c_block) in a
            .chunks_exact(BLOCK * kp)
            .zip(c.chunks_exact_mut(BLOCK * BLOCK))
        {
            // SAFETY: tiles are configured on this thread; the operands' lengths are what
            // `micro` asserts.
            unsafe { micro(a_block, b, kp, c_block) };
        }
        // SAFETY: releases this thread's tile state, configured just above.
        unsafe { std::arch::asm!("tilerelease", options(nostack, nomem)) };
    }
}

/// An AMX tile configuration (palette 1): all eight tiles 16 rows x 64 bytes.
#[cfg(target_arch = "x86_64")]
#[repr(C, align(64))]
struct TileConfig {
    palette: u8,
    start_row: u8,
    reserved: [u8; 14],
    bytes_per_row: [u16; 16],
    rows: [u8; 16],
}

#[cfg(target_arch = "x86_64")]
impl TileConfig {
    /// Eight 16 x 64-byte tiles: C in tmm0-3, A in tmm4-5, B in tmm6-7.
    fn new() -> Self {
        let mut config = Self {
            palette: 1,
            start_row: 0,
            reserved: [0; 14],
            bytes_per_row: [0; 16],
            rows: [0; 16],
        };
        config.bytes_per_row[..8].fill(64);
        config.rows[..8].fill(16);
        config
    }

    /// `ldtilecfg` on the calling thread.
    ///
    /// # Safety
    /// The CPU has AMX-TILE and the process has tile data permission.
    unsafe fn load(&self) {
        // SAFETY: `self` is a 64-byte configuration block (caller: AMX usable).
        unsafe {
            std::arch::asm!(
                "ldtilecfg [{cfg}]",
                cfg = in(reg) self as *const Self,
                options(nostack, readonly),
            );
        }
    }
}

/// `c [32][32] = a . b` over all of K: `a` is 32 bf16 input rows of `kp`, `b` two VNNI blocks
/// (32 columns); `c[i * 32 + j]` is output column j of input row i.
///
/// # Safety
/// Tiles configured by [`TileConfig::load`] on this thread (lengths are asserted);
/// `kp` a positive multiple of 32.
#[cfg(target_arch = "x86_64")]
unsafe fn micro(a: &[u16], b: &[u16], kp: usize, c: &mut [f32]) {
    assert!(a.len() == BLOCK * kp && b.len() == BLOCK * kp && c.len() == BLOCK * BLOCK);
    debug_assert!(kp.is_multiple_of(K_STEP) && kp > 0);
    let lda = kp * 2;
    let a0 = a.as_ptr();
    let b0 = b.as_ptr();
    // SAFETY: every tile load reads 16 rows of 64 bytes: A rows at `lda` strides from a0 (a1: 16
    // rows on), advancing 64 bytes per step within the `kp` row; B at 64-byte strides, 1024
    // bytes (16 K pairs) per step within one VNNI block of `16 * kp` values (b1: the second). The four
    // stores write 16 rows of 64 bytes at 128-byte strides, inside the 4 KiB `c`.
    unsafe {
        let a1 = a0.add(TILE * kp);
        let b1 = b0.add(TILE * kp);
        let c1 = c.as_mut_ptr().add(TILE * BLOCK);
        std::arch::asm!(
            "tilezero tmm0",
            "tilezero tmm1",
            "tilezero tmm2",
            "tilezero tmm3",
            "2:",
            "tileloadd tmm4, [{a0} + {lda}*1]",
            "tileloadd tmm5, [{a1} + {lda}*1]",
            "tileloadd tmm6, [{b0} + {s64}*1]",
            "tileloadd tmm7, [{b1} + {s64}*1]",
            "tdpbf16ps tmm0, tmm4, tmm6",
            "tdpbf16ps tmm1, tmm4, tmm7",
            "tdpbf16ps tmm2, tmm5, tmm6",
            "tdpbf16ps tmm3, tmm5, tmm7",
            "add {a0}, 64",
            "add {a1}, 64",
            "add {b0}, 1024",
            "add {b1}, 1024",
            "dec {steps}",
            "jnz 2b",
            "tilestored [{c0} + {ldc}*1], tmm0",
            "tilestored [{c0} + {ldc}*1 + 64], tmm1",
            "tilestored [{c1} + {ldc}*1], tmm2",
            "tilestored [{c1} + {ldc}*1 + 64], tmm3",
            a0 = inout(reg) a0 => _,
            a1 = inout(reg) a1 => _,
            b0 = inout(reg) b0 => _,
            b1 = inout(reg) b1 => _,
            steps = inout(reg) kp / K_STEP => _,
            lda = in(reg) lda,
            s64 = in(reg) 64usize,
            c0 = in(reg) c.as_mut_ptr(),
            c1 = in(reg) c1,
            ldc = in(reg) BLOCK * 4,
            options(nostack),
        );
    }
}
