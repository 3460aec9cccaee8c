//! Flash and RAM use, from cortex-m-rt's linker symbols and a painted stack.
//!
//! Flash: everything from the start of FLASH to the end of the `.data` load image
//! (vector table, `.text`, `.rodata` with the embedded model, `.data` initialisers).
//! RAM: the statics (`.data`, `.bss`, `.uninit`, from RAM's start to `__sheap`) plus the peak
//! stack depth, found by painting the free RAM below the stack pointer at boot and looking
//! for the lowest overwritten word after the run.

use core::ptr::{addr_of, read_volatile, write_volatile};
use core::sync::atomic::{AtomicUsize, Ordering};

const PAINT: u32 = 0xC0FF_EE11;
/// How far below the stack pointer painting stops (the painting code's own frame).
const PAINT_MARGIN: usize = 256;
/// Stack painted below the stack pointer; the workspace and scratch live in statics, so the
/// step needs far less than this.
const PAINT_DEPTH: usize = 256 * 1024;

extern "C" {
    static __sdata: u32;
    static __edata: u32;
    static __sidata: u32;
    static __sheap: u32;
    static _ram_start: u32;
    static _stack_start: u32;
    static _flash_start: u32;
}

fn addr(sym: *const u32) -> usize {
    sym as usize
}

/// Bytes of FLASH the image occupies (code, read-only data, `.data` initialisers).
pub fn flash_bytes() -> usize {
    // Only the addresses of linker symbols are taken, never their contents.
    let data_len = addr(addr_of!(__edata)) - addr(addr_of!(__sdata));
    addr(addr_of!(__sidata)) + data_len - addr(addr_of!(_flash_start))
}

/// Bytes of RAM taken by statics (`.data`, `.bss`, `.uninit`).
pub fn static_ram_bytes() -> usize {
    addr(addr_of!(__sheap)) - addr(addr_of!(_ram_start))
}

fn stack_top() -> usize {
    addr(addr_of!(_stack_start))
}

/// The painted range `[lo, hi)`, set once by [`paint_stack`].
static PAINTED: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

/// Fills the free RAM below the current stack pointer with a pattern; call once at boot.
/// Calling it again (from a shallower frame than the measured code) restarts the peak.
pub fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize;
    let heap = addr(addr_of!(__sheap));
    let hi = (sp - PAINT_MARGIN) & !3;
    let lo = hi.saturating_sub(PAINT_DEPTH).max(heap);
    PAINTED[0].store(lo, Ordering::Relaxed);
    PAINTED[1].store(hi, Ordering::Relaxed);
    let mut p = lo;
    while p < hi {
        // SAFETY: [lo, hi) lies between the end of the statics and below the live stack
        // frame (with a margin), so it is unused RAM; p is 4-aligned.
        unsafe { write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// Peak stack depth in bytes since [`paint_stack`] (the lowest overwritten word).
/// Saturates at the painted depth if the stack went deeper than it.
pub fn peak_stack_bytes() -> usize {
    let (lo, hi) = (
        PAINTED[0].load(Ordering::Relaxed),
        PAINTED[1].load(Ordering::Relaxed),
    );
    if hi == 0 {
        return 0;
    }
    let mut p = lo;
    // SAFETY: the range `paint_stack` wrote (or empty); reading RAM words is always valid.
    while p < hi && unsafe { read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    stack_top() - p
}

/// RAM in use: statics plus the peak stack.
pub fn ram_bytes() -> usize {
    static_ram_bytes() + peak_stack_bytes()
}
