//! Board support for the DREAMer-VXS firmware on QEMU's `mps2-an500` (Cortex-M7).
//!
//! Everything the binaries share: semihosting output and exit (so QEMU ends with the
//! firmware's status), an instruction counter built on SysTick, a global allocator that
//! fails the run if anything allocates, stack painting for the peak-RAM figure, and the
//! linker-symbol arithmetic for the flash and RAM figures.
#![no_std]
#![deny(missing_docs)]

pub mod alloc_trap;
pub mod counter;
pub mod memory;

use cortex_m_semihosting::debug;
pub use cortex_m_semihosting::hprintln;

/// The 4 bytes of little-endian word `i` of `bytes` (the `gen/*.bin` files the host tool
/// writes).
pub fn word_at(bytes: &[u8], i: usize) -> [u8; 4] {
    let b = &bytes[4 * i..4 * i + 4];
    [b[0], b[1], b[2], b[3]]
}

/// Little-endian f32 number `i` of `bytes`.
pub fn f32_at(bytes: &[u8], i: usize) -> f32 {
    f32::from_le_bytes(word_at(bytes, i))
}

/// Ends the QEMU run: status 0 when `ok`, non-zero otherwise (semihosting `SYS_EXIT`).
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached without a debugger/semihosting host; spin rather than return.
    loop {
        cortex_m::asm::bkpt();
    }
}

/// Prints `mcu: FAIL <why>` and ends the run with a non-zero status.
pub fn fail(why: &str) -> ! {
    hprintln!("mcu: FAIL {}", why);
    exit(false)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("mcu: FAIL panic: {}", info);
    exit(false)
}
