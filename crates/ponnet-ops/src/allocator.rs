//! Keeping the training step's buffers in the process instead of handing them back to the
//! kernel after every op.
//!
//! A training step allocates and frees the same large buffers (activations, im2col columns,
//! gradients) every step. glibc's malloc serves the largest from fresh `mmap`s and gives
//! freed memory back at the top of its heaps, so each step faulted in and zeroed its pages
//! again: a b8 96² PonNet step took ~18,800 page faults (73 MB). With freed buffers kept
//! (mmap threshold at its 32 MiB maximum, no trimming) it takes ~120 (docs/performance.md).

/// What [`keep_freed_buffers`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Allocator {
    /// glibc's malloc now keeps freed buffers of up to 32 MiB for reuse and trims nothing.
    Kept,
    /// `GLIBC_TUNABLES` already sets malloc's behaviour: left as the user asked.
    UserTuned,
    /// Not glibc (or glibc refused the settings): the allocator is as it was.
    Unchanged,
}

/// The mmap threshold: glibc's largest (32 MiB on 64-bit targets).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 << 20;

/// Lets glibc's malloc keep freed buffers for the next step (process-wide, once is enough):
/// what the trainer calls before its first step. The resident size then stays at the step's
/// peak between steps. Does nothing where `GLIBC_TUNABLES` names a `glibc.malloc` setting
/// or the C library is not glibc.
pub fn keep_freed_buffers() -> Allocator {
    if user_tuned() {
        return Allocator::UserTuned;
    }
    set_thresholds()
}

/// Whether `GLIBC_TUNABLES` names a `glibc.malloc` setting.
fn user_tuned() -> bool {
    std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("glibc.malloc."))
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn set_thresholds() -> Allocator {
    // SAFETY: mallopt only changes malloc's thresholds; it is thread-safe (takes the arena
    // locks) and returns 0 where it refuses a value.
    let kept = unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX) == 1
    };
    if kept {
        Allocator::Kept
    } else {
        Allocator::Unchanged
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set_thresholds() -> Allocator {
    Allocator::Unchanged
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn thread_faults() -> i64 {
        // SAFETY: getrusage writes one rusage struct, zeroed here first.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        assert_eq!(
            unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) },
            0
        );
        usage.ru_minflt
    }

    /// Faults taken by allocating, filling and freeing a buffer of `bytes`.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn faults_of_a_buffer(bytes: usize) -> i64 {
        let before = thread_faults();
        let buffer = std::hint::black_box(vec![1u8; bytes]);
        drop(buffer);
        thread_faults() - before
    }

    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn a_freed_buffer_is_reused_without_faulting_its_pages_in_again() {
        if user_tuned() {
            assert_eq!(keep_freed_buffers(), Allocator::UserTuned);
            return;
        }
        assert_eq!(keep_freed_buffers(), Allocator::Kept);
        let bytes = 16 << 20; // 4,096 pages, below the mmap threshold
        let first = faults_of_a_buffer(bytes);
        let again = faults_of_a_buffer(bytes);
        assert!(first >= 1000, "the first buffer took {first} faults");
        assert!(
            again < 100,
            "the reused buffer took {again} faults (first {first})"
        );
        // Once more is harmless: the same settings again.
        assert_eq!(keep_freed_buffers(), Allocator::Kept);
    }
}
