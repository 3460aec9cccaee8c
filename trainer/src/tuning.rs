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
