//! A global allocator that ends the run if anything allocates.
//!
//! faer references `alloc`, so a firmware linking it needs a `#[global_allocator]`; the
//! runtime promises never to use it. Instead of a heap that could hide an allocation, this
//! one reports the request over semihosting and refuses it (returns null); the standard
//! allocation-error path then panics, and the panic handler exits QEMU with a failure
//! status. (Exiting from inside `alloc` itself is not an option: LLVM assumes allocator
//! functions return, and compiled a never-returning one into a trap.)

use core::alloc::{GlobalAlloc, Layout};

/// The trapping allocator (installed as the global allocator of this crate).
pub struct TrapAlloc;

// SAFETY: `alloc` always returns null, which the GlobalAlloc contract allows (allocation
// failure); `dealloc` can only be reached with a pointer from `alloc`, which cannot exist.
unsafe impl GlobalAlloc for TrapAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        crate::hprintln!(
            "mcu: FAIL heap allocation of {} bytes (align {})",
            layout.size(),
            layout.align()
        );
        core::ptr::null_mut()
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {
        crate::hprintln!("mcu: FAIL heap deallocation");
    }
}

#[global_allocator]
static ALLOCATOR: TrapAlloc = TrapAlloc;
