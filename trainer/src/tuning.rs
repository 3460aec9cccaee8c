//! Process-wide settings that make candle fast on a small CPU.
//!
//! candle 0.11 runs large element-wise ops on its own spinning thread pool (one worker per
//! extra core), next to rayon's pool that faer, gemm and our conv ops use. On a 2-core
//! machine the two pools fight: the calling thread spins in candle's barrier while its
//! worker waits to be scheduled. Measured with `vxs bench train --preset paper
//! --small-only` on a loaded 2-core machine (docs/training-speed.md): 2.3-3.4 s per 16 x 32
//! update with candle's pool, 0.84-0.98 s without it; the numbers are bit-identical.
//! Element-wise ops are memory-bound, so one thread loses little.
//!
//! candle also asks for the thread count on every matmul and, unless `RAYON_NUM_THREADS`
//! is set, answers by reading `/proc/cpuinfo` (about 5 % of a small update in `perf`).
//!
//! mimalloc, the `vxs` allocator, hands freed memory back to the OS after 10 ms by default.
//! An update frees its multi-MB tensors and the next one allocates them again, so their
//! pages fault in afresh and the kernel zeroes them: 14 % of a paper-size behaviour update
//! in `perf` (`clear_page`), 80 000 page faults over four updates.

/// Turns candle's element-wise thread pool off (`CANDLE_NUM_THREADS=1`) and fixes
/// `RAYON_NUM_THREADS` to the available cores, each unless the user set it. Call at the
/// start of `main`, before any tensor op and before other threads exist (candle reads the
/// first variable once, when its pool is first used).
pub fn configure_threads() {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let n = std::thread::available_parallelism().map_or(1, |n| n.get());
        std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    }
}

/// mimalloc's index of `purge_delay` in its `mi_option_e` (v3, the version
/// libmimalloc-sys 0.1.49 builds; the crate does not name this option). The test
/// `purge_delay_index_is_right` checks it by its effect.
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

/// Makes mimalloc keep freed memory instead of purging it back to the OS
/// (`MIMALLOC_PURGE_DELAY=-1`), unless the user set that variable. The process then keeps
/// its peak memory, which training reaches in its first update anyway; in exchange no
/// update pays for page faults and zeroing. Measured on the paper-size behaviour update
/// (`vxs bench train --behaviour-only`, alternating runs): 3.97 / 3.84 s -> 3.54 / 3.28 s,
/// page faults 86 000 -> 1 000.
pub fn configure_allocator() {
    if std::env::var_os("MIMALLOC_PURGE_DELAY").is_none() {
        // SAFETY: sets one of mimalloc's integer options; any value is valid for it.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minor page faults of the calling thread so far (`/proc/thread-self/stat`, field 10).
    fn minor_faults() -> Option<u64> {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
        // The command name (field 2) may hold spaces: count from the closing parenthesis.
        let rest = &stat[stat.rfind(')')? + 1..];
        rest.split_whitespace().nth(7)?.parse().ok()
    }

    /// Faults taken by allocating, touching and freeing 64 MB twice, the second time after
    /// mimalloc has had time to purge the first block.
    fn faults_of_a_second_allocation() -> Option<u64> {
        const N: usize = 64 << 20;
        let touch = || {
            // SAFETY: a fresh block of N bytes, written within bounds and freed once.
            unsafe {
                let p = libmimalloc_sys::mi_malloc(N) as *mut u8;
                assert!(!p.is_null());
                for i in (0..N).step_by(4096) {
                    p.add(i).write_volatile(1);
                }
                libmimalloc_sys::mi_free(p as *mut _);
            }
        };
        touch();
        std::thread::sleep(std::time::Duration::from_millis(300));
        // Deferred purges run on later allocator calls.
        // SAFETY: collecting is always allowed.
        unsafe { libmimalloc_sys::mi_collect(false) };
        let before = minor_faults()?;
        touch();
        Some(minor_faults()? - before)
    }

    /// With purging on at once (0) the second 64 MB block faults in again; with purging off
    /// (-1, what `configure_allocator` sets) it reuses the first block's pages. If the
    /// option index were wrong, both would behave the same.
    #[test]
    fn purge_delay_index_is_right() {
        // Own thread: the counts are per thread, and the other tests allocate elsewhere.
        let r = std::thread::spawn(|| {
            // SAFETY: as in configure_allocator.
            unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, 0) };
            let purged = faults_of_a_second_allocation();
            unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
            let kept = faults_of_a_second_allocation();
            (purged, kept)
        })
        .join()
        .unwrap();
        let (Some(purged), Some(kept)) = r else {
            eprintln!("no /proc/thread-self/stat: not checked");
            return;
        };
        eprintln!("page faults of the second 64 MB: purged {purged}, kept {kept}");
        assert!(
            purged >= 16 && kept * 4 < purged,
            "faults: purged {purged}, kept {kept}"
        );
    }
}
