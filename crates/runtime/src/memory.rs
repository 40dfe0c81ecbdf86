//! The process's allocator settings. glibc's malloc maps every block above its mmap threshold
//! (at most 32 MiB) on its own and unmaps it when freed, and hands the heap's free top back to
//! the kernel above its trim threshold, so each training step's fresh activations and weight
//! gradients (the heads' are 105 MB each at full size) fault in and zero their pages again. Here
//! every block comes from the heap and freed memory stays there for the next step, as PyTorch's
//! CPU users get from jemalloc or tcmalloc: the process keeps its peak resident set, so the
//! `egopat3d` binary sets this for the commands that train (`train`, `demo`, `table`) and leaves
//! `predict` and `serve` on glibc's defaults. (glibc still maps blocks above 64 MiB that a
//! secondary thread's arena cannot hold; tensors that large are allocated by the thread running
//! the graph, on the main heap.)

/// Every block from the heap, none mapped on its own, and the heap never trimmed (glibc reads
/// -1 as the largest threshold). Nothing changes elsewhere than glibc, or with
/// `EGOPAT3D_MALLOC=system` (glibc's defaults, for comparison).
pub fn reuse_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("EGOPAT3D_MALLOC").is_none_or(|v| v != "system") {
        // SAFETY: mallopt only sets allocator parameters; it is called before threads allocate.
        let set = unsafe {
            [
                libc::mallopt(libc::M_MMAP_MAX, 0),
                libc::mallopt(libc::M_TRIM_THRESHOLD, -1),
                libc::mallopt(libc::M_TOP_PAD, 256 << 20),
            ]
        };
        if set.contains(&0) {
            tracing::warn!("glibc refused an allocator setting (mallopt returned {set:?})");
        }
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far.
    fn thread_faults() -> i64 {
        // SAFETY: getrusage writes one rusage struct, which `usage` is.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        assert_eq!(
            unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) },
            0
        );
        usage.ru_minflt
    }

    /// Faults taken while a fresh 40 MiB buffer is written once and dropped.
    fn faults_of_one_buffer() -> i64 {
        let before = thread_faults();
        let mut buffer = vec![0u8; 40 << 20];
        for page in buffer.chunks_mut(4096) {
            page[0] = 1;
        }
        std::hint::black_box(&buffer);
        drop(buffer);
        thread_faults() - before
    }

    /// With the setting, a block above glibc's largest mmap threshold (32 MiB), freed, is reused
    /// by the next one of its size without faulting its pages in again (with
    /// `EGOPAT3D_MALLOC=system`, glibc's defaults, all 10,240 fault again).
    #[test]
    fn a_freed_large_block_is_reused_without_page_faults() {
        reuse_freed_memory();
        let pages = (40 << 20) / 4096;
        let first = faults_of_one_buffer();
        let second = faults_of_one_buffer();
        assert!(
            second < pages / 10,
            "the second buffer faulted {second} of {pages} pages (the first {first})"
        );
    }
}
