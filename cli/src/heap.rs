//! The binary's heap policy: keep freed memory for the next training step instead of handing it
//! back to the kernel.
//!
//! # Why
//! A training step allocates and frees the same few-megabyte buffers every time (the batch, the
//! host copies of the parameters and gradients, Adam's arithmetic). glibc's defaults return them
//! to the kernel (freed `mmap` chunks, and the top of the heap beyond 128 KiB), so the next step
//! page-faults them in again: in a level-0 step at batch 200 (flex f32, 2 cores, `perf record` of
//! `qcreep bench step --level 0`) a fifth of the samples were in the kernel's page-fault and
//! `munmap`/`brk` paths. Reproduce with `MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TOP_PAD_=67108864
//! MALLOC_TRIM_THRESHOLD_=536870912 qcreep bench step --level 0` against the same command with
//! `MALLOC_PERTURB_=0` (glibc's default; any `MALLOC_*` variable turns this policy off); the measured ratio is
//! in the performance log.
//!
//! # What
//! Chunks up to 32 MiB (glibc's largest threshold on 64-bit) come from the heap, not from their own
//! `mmap`; the heap grows 64 MiB at a time and is trimmed only beyond 512 MiB of free space at its
//! top. A process keeps at most that much freed memory.
#![allow(unsafe_code)]

/// Apply the policy, unless the environment sets any glibc `MALLOC_*` tunable (the user's choice
/// wins) or the C library is not glibc.
pub fn retain() {
    if std::env::vars_os().any(|(k, _)| k.to_string_lossy().starts_with("MALLOC_") || k.to_string_lossy() == "GLIBC_TUNABLES") {
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; it is called before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}
