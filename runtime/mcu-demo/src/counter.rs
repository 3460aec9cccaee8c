//! Instruction counting with SysTick under `qemu-system-arm -icount shift=0`.
//!
//! With `-icount shift=0` QEMU advances virtual time by 1 ns per guest instruction, and the
//! mps2 boards clock SysTick's core source at 25 MHz, so the counter moves one tick per 40
//! instructions (`instructions = ticks * 40`, resolution 40 instructions; docs/design.md §9).
//! SysTick is a 24-bit down-counter: it runs with the largest reload and an exception
//! counts the wraps, so long runs (> 2^24 ticks = 671 M instructions) stay correct.

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::exception;

/// Guest instructions per SysTick tick under `-icount shift=0`.
pub const INSTRUCTIONS_PER_TICK: u64 = 40;

const RELOAD: u32 = 0x00FF_FFFF;
static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Starts SysTick from the core clock with the largest reload and the wrap exception on.
pub fn start(mut syst: SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
    // The counter starts at 0 and reloads on the first tick without a wrap exception;
    // wait for that reload so `ticks` never sees the pre-reload 0.
    while SYST::get_current() == 0 {}
}

/// Ticks since [`start`] (monotonic, wrap-corrected).
pub fn ticks() -> u64 {
    loop {
        let before = WRAPS.load(Ordering::Relaxed);
        let current = SYST::get_current();
        // A wrap between the two reads would pair an old wrap count with a new value.
        if WRAPS.load(Ordering::Relaxed) == before {
            return u64::from(before) * (u64::from(RELOAD) + 1) + u64::from(RELOAD - current);
        }
    }
}

/// Guest instructions executed by `f` (its result is returned alongside), within 40 plus the
/// few instructions of the two counter reads.
pub fn measure<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let t0 = ticks();
    let out = f();
    let t1 = ticks();
    (out, (t1 - t0) * INSTRUCTIONS_PER_TICK)
}

/// Runs exactly `2 * iterations` instructions (a `subs`/`bne` loop), to calibrate the counter.
pub fn counted_loop(iterations: u32) {
    if iterations == 0 {
        return;
    }
    // SAFETY: touches only the scratch register it declares; no memory, no stack.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) iterations => _,
            options(nomem, nostack),
        );
    }
}
