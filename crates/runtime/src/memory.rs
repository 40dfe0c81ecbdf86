//! The process's allocator settings. glibc's malloc hands every freed block above its mmap
//! threshold back to the kernel, so that each training step's fresh activations and gradients
//! fault in and zero their pages again (about a fifth of a full-size step on flex): here freed
//! blocks up to the largest threshold glibc allows stay in the heap for the next step, as
//! PyTorch's CPU users get from jemalloc or tcmalloc.

/// The largest mmap threshold glibc accepts (half its 64 MiB heap on 64-bit targets).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;

/// Keeps freed memory for reuse: blocks up to 32 MiB from the heap, and the heap's free top
/// returned to the kernel only above 1 GiB. Nothing changes elsewhere than glibc, or with
/// `EGOPAT3D_MALLOC=system` (glibc's defaults, for comparison).
pub fn reuse_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("EGOPAT3D_MALLOC").is_none_or(|v| v != "system") {
        // SAFETY: mallopt only sets allocator parameters; it is called before threads allocate.
        let set = unsafe {
            [
                libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD),
                libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30),
                libc::mallopt(libc::M_TOP_PAD, 256 << 20),
            ]
        };
        if set.contains(&0) {
            tracing::warn!("glibc refused an allocator setting (mallopt returned {set:?})");
        }
    }
}
