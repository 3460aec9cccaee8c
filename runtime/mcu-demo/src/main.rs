//! Boot smoke test until the policy lands: prints and exits.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use vxs_mcu_demo::{counter, hprintln, memory};

#[entry]
fn main() -> ! {
    memory::paint_stack();
    let cp = cortex_m::Peripherals::take().unwrap_or_else(|| vxs_mcu_demo::fail("peripherals"));
    counter::start(cp.SYST);
    let (_, n) = counter::measure(|| counter::counted_loop(2_000_000));
    hprintln!(
        "mcu: boot ok instructions={} flash_bytes={} ram_bytes={}",
        n,
        memory::flash_bytes(),
        memory::ram_bytes()
    );
    vxs_mcu_demo::exit(true)
}
