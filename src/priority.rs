//! Thread priority for work that should only fill idle core time (the
//! background Chamfer, `episode.gif`'s encoder).

/// Sets the calling thread's nice value to 19 (Linux; elsewhere nothing).
/// A failure leaves the priority as it was: only the timing would differ.
pub fn lower_this_threads_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: gettid and setpriority take and return plain integers; on
    // Linux PRIO_PROCESS with a thread id sets that thread's nice value.
    unsafe {
        let tid = libc::gettid();
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19);
    }
}
