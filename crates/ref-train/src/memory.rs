//! The allocator setting training needs.
//!
//! burn allocates a fresh buffer for almost every tensor operation, and a training step of
//! 128 x 128 pairs makes tensors of tens to hundreds of megabytes. glibc's `malloc` serves
//! blocks above its mmap threshold (at most 32 MiB by its dynamic rule) with `mmap` and gives
//! them back with `munmap` on free, so every such operation page-faulted its whole output in
//! again: a third of a step's time went to the kernel's page-fault and page-zeroing paths
//! (`perf`: `do_user_addr_fault`, `post_alloc_hook`, `zap_vma_range`). Raising the mmap and
//! trim thresholds keeps freed memory in the heap for the next step, and made a ReF step 1.6x
//! faster (docs/benchmarks.md, "Training step time"). The process then keeps its peak step
//! footprint, which is what a training run needs anyway.

/// Keeps freed blocks up to 1 GiB in glibc's heap instead of unmapping them. Process-wide,
/// idempotent; does nothing off glibc.
pub fn keep_freed_memory() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(set_thresholds);
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn set_thresholds() {
    // SAFETY: `mallopt` only changes two tuning parameters of glibc's allocator; it is
    // thread-safe (it takes the arena lock) and has no memory-safety preconditions. A refused
    // value (return 0) leaves the old setting, which is correct, only slower.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set_thresholds() {}
