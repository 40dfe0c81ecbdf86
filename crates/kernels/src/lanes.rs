//! The AVX-512 lane mask every kernel uses for a vector's worth of values or fewer.

/// Mask of the first `lanes` lanes of a 16-lane vector (all of them for `lanes >= 16`).
#[cfg(target_arch = "x86_64")]
pub(crate) fn mask(lanes: usize) -> core::arch::x86_64::__mmask16 {
    if lanes >= 16 {
        u16::MAX
    } else {
        (1 << lanes) - 1
    }
}
