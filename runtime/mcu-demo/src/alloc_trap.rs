//! A global allocator that ends the run if anything allocates.
//!
//! faer references `alloc`, so a firmware linking it needs a `#[global_allocator]`; the
//! runtime promises never to use it. Instead of a heap that could hide an allocation, this
//! one reports the request over semihosting and exits QEMU with a failure status.

use core::alloc::{GlobalAlloc, Layout};

/// The trapping allocator (installed as the global allocator of this crate).
pub struct TrapAlloc;

// SAFETY: `alloc` never returns (it ends the program), so no pointer it "returns" is ever
// used; `dealloc` can only be reached with a pointer from `alloc`, which cannot exist.
unsafe impl GlobalAlloc for TrapAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        crate::hprintln!(
            "mcu: FAIL heap allocation of {} bytes (align {})",
            layout.size(),
            layout.align()
        );
        crate::exit(false)
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {
        crate::fail("heap deallocation")
    }
}

#[global_allocator]
static ALLOCATOR: TrapAlloc = TrapAlloc;
