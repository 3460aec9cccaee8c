//! Proves the trapping allocator: allocates once, which must end the run with a `mcu: FAIL`
//! line naming the 16-byte allocation and a non-zero exit status (checked by
//! `scripts/mcu-run`). Depending on inlining the allocator's own message or only the
//! allocation-error panic ("memory allocation of 16 bytes failed") is printed.
#![no_std]
#![no_main]

extern crate alloc;

use cortex_m_rt::entry;
use vxs_mcu_demo::hprintln;

#[entry]
fn main() -> ! {
    // black_box: LLVM may otherwise elide an allocation whose memory is never observed.
    let v = core::hint::black_box(alloc::vec![1u8; 16]);
    // Only reached if the allocator returned: that is the failure this binary exists to catch.
    hprintln!(
        "alloc-trap: allocation of {} bytes succeeded",
        v.len() + usize::from(v[3]) - 1
    );
    vxs_mcu_demo::exit(true)
}
