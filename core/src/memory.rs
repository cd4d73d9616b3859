//! The allocator's policy for a learning process (glibc on Linux; elsewhere nothing): what it
//! keeps of the memory it is given back, and when it hands it to the kernel.
//!
//! An update allocates and frees the same buffers every round: each pass's outputs, the
//! gradients, the packed panels, a few MB in all, most of them larger than glibc's default
//! `mmap` threshold. With its defaults glibc either maps and unmaps each of them, or (once its
//! dynamic threshold has risen past them) keeps them in an arena whose free top it hands back
//! to the kernel as soon as it exceeds twice the largest block it has mapped. Either way every
//! round faulted its buffers in again page by page, and each fault zeroes a page in the kernel.
//! [`keep_freed_memory`] sets both thresholds once for a process that learns, so that a
//! round's buffers stay mapped for the next; the resident memory is the rounds' high-water
//! mark, as before, plus what the arenas keep free (up to the trim threshold each).
//! [`release_free_memory`] hands the free pages back on purpose, after work that allocates
//! large buffers once in a while (a checkpoint).
//!
//! Not an allocator of the project's own or a crate's (mimalloc, jemalloc): glibc's does the
//! work once told how much to keep, and two `mallopt` calls need no C build.

/// Blocks at least this large are mapped for themselves, and unmapped when freed: glibc's own
/// ceiling for its dynamic threshold, above any buffer an update makes.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: i32 = 32 << 20;

/// An arena's free top is handed back to the kernel once it is larger than this.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: i32 = 64 << 20;

/// Keeps freed memory mapped for reuse (see the module's doc), for the whole process from the
/// call on: call it before learning starts, in a process that learns (one that only acts
/// gains nothing and keeps more memory). Calling it again changes nothing. False where glibc
/// refused a setting; true on other allocators, which keep their own policy.
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets glibc's own parameters; the values are in its ranges.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    true
}

/// Hands the allocator's free pages back to the system (glibc's `malloc_trim`), after work
/// that allocates large buffers once in a while (a checkpoint): glibc otherwise keeps them
/// for reuse, and the process's resident memory stays at its high-water mark. Nothing on other
/// allocators.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own arenas; 0 keeps no pad.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Page faults the calling thread has taken so far (`getrusage(RUSAGE_THREAD)`).
    fn minor_faults_of_this_thread() -> i64 {
        let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: getrusage writes the struct it is given, which lives for the call.
        let ok = unsafe { libc::getrusage(libc::RUSAGE_THREAD, usage.as_mut_ptr()) };
        assert_eq!(ok, 0, "getrusage");
        // SAFETY: initialised by the successful call (zeroed before it in any case).
        unsafe { usage.assume_init() }.ru_minflt
    }

    /// Allocates a round's worth of buffers of an update's sizes, writes every page of them,
    /// and frees them all at once, as a round's passes do.
    fn a_round_of_buffers() {
        let buffers: Vec<Vec<f32>> = (0..16)
            .map(|i| {
                let mut v = Vec::with_capacity((256 + 16 * i) * 512);
                v.resize(v.capacity(), 1.0);
                v
            })
            .collect();
        std::hint::black_box(&buffers);
    }

    #[test]
    fn a_round_s_buffers_freed_and_allocated_again_fault_no_pages_in_again() {
        assert!(keep_freed_memory(), "glibc refused the thresholds");
        // The first rounds map the pages (and settle the arena this thread allocates from).
        for _ in 0..3 {
            a_round_of_buffers();
        }
        let before = minor_faults_of_this_thread();
        let rounds = 20;
        for _ in 0..rounds {
            a_round_of_buffers();
        }
        let faults = minor_faults_of_this_thread() - before;
        // A round writes thousands of pages, each faulted in again if the allocator handed
        // them back between rounds.
        assert!(
            faults < 100,
            "{faults} page faults over {rounds} rounds of the same buffers"
        );
    }
}
