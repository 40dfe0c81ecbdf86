//! Which instruction sets the kernels may use on this CPU (detected once per process).

use std::sync::OnceLock;

/// AVX-512 F (the GEMV, direct, depthwise and output-pass kernels).
pub(crate) fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// AVX2 and FMA (the f32 GEMV on CPUs without AVX-512).
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The bf16 multiply units this CPU has, by name ("AMX", "AVX512-BF16"), or none: where it has
/// none, a bf16 layer runs the f32 kernels on its bf16-rounded weights (the same products, at
/// f32's speed, instead of widening bf16 in software).
pub fn bf16_units() -> Option<&'static str> {
    if has_amx() {
        return Some("AMX");
    }
    if has_avx512_bf16() {
        return Some("AVX512-BF16");
    }
    None
}

/// AVX-512 F and AVX512-BF16 (`vdpbf16ps`, the many-row bf16 kernel on CPUs without AMX).
pub(crate) fn has_avx512_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// AMX-TILE and AMX-BF16 are present and Linux granted this process the tile data state.
pub(super) fn has_amx() -> bool {
    static AMX: OnceLock<bool> = OnceLock::new();
    *AMX.get_or_init(detect_amx)
}

/// `arch_prctl` request for permission to use an extended state component.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;

/// The XSAVE component number of AMX tile data.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
const XFEATURE_XTILEDATA: libc::c_long = 18;

/// CPUID leaf 7 EDX bits: AMX-BF16 (22) and AMX-TILE (24).
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect_amx() -> bool {
    let leaf7 = std::arch::x86_64::__cpuid_count(7, 0);
    let amx_bf16 = leaf7.edx & (1 << 22) != 0;
    let amx_tile = leaf7.edx & (1 << 24) != 0;
    if !(amx_bf16 && amx_tile && has_avx512()) {
        return false;
    }
    // SAFETY: ARCH_REQ_XCOMP_PERM only reads its two integer arguments; the permission it grants
    // is process-wide (tile configuration itself is per thread and set by every kernel call).
    let granted = unsafe {
        libc::syscall(
            libc::SYS_arch_prctl,
            ARCH_REQ_XCOMP_PERM,
            XFEATURE_XTILEDATA,
        )
    };
    granted == 0
}

/// AMX is only used on x86-64 Linux (the permission request is a Linux system call).
#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect_amx() -> bool {
    false
}
