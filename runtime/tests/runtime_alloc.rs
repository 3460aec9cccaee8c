//! No heap allocation inside a step: a counting global allocator watches every call.
//! (Its own test binary, so other tests cannot allocate concurrently in the counted window.)

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use vxs_runtime::{
    Arch, Heads, Imagined, Kernels, LaserScan, Model, ModelWriter, Policy, Precision,
};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steps_never_allocate() {
    for (arch, p) in [
        (Arch::PAPER, Precision::F32),
        (Arch::PAPER, Precision::Int8),
        (Arch::TINY, Precision::Int4),
        (Arch::TINY, Precision::Int4G64),
    ] {
        let mut w = ModelWriter::random(arch, Heads::ALL, 11).unwrap();
        w.set_precision(p);
        let bytes = w.to_aligned().unwrap();
        let inputs = common::scans(3, 4, 360);
        let mut nasty = vec![f32::NAN; 360];
        nasty[1] = f32::INFINITY;
        nasty[2] = -1e30;
        let ranges: Vec<f32> = (0..270).map(|i| 1.0 + (i % 7) as f32).collect();
        let laser = LaserScan {
            angle_min: -2.35,
            angle_increment: 0.0175,
            ranges: &ranges,
            range_min: 0.1,
            range_max: 30.0,
        };
        let mut imagined = [Imagined::default(); 8];

        let before = ALLOCS.load(Ordering::SeqCst);
        let model = Model::from_bytes(&bytes).unwrap();
        let loaded = ALLOCS.load(Ordering::SeqCst);
        assert_eq!(loaded, before, "{p:?}: Model::from_bytes allocated");
        let mut ws = vec![0.0f32; model.workspace_len()];
        // Portable kernels: creating a policy allocates nothing either.
        let made = ALLOCS.load(Ordering::SeqCst);
        {
            let portable = Policy::with_kernels(&model, &mut ws, Kernels::Portable).unwrap();
            assert_eq!(portable.heap_bytes(), 0);
        }
        // Nor does `without_heap` with the detected kernels (what the C API makes).
        {
            let fast = Policy::without_heap(&model, &mut ws, Kernels::detect()).unwrap();
            assert_eq!((fast.heap_bytes(), fast.kernels()), (0, Kernels::detect()));
        }
        assert_eq!(
            ALLOCS.load(Ordering::SeqCst),
            made,
            "{p:?}: Policy::with_kernels allocated"
        );
        // The detected kernels: only a policy that reports heap bytes (the AVX2 host's
        // tiled int4 copy) allocated when it was made.
        let made = ALLOCS.load(Ordering::SeqCst);
        let mut policy = Policy::new(&model, &mut ws).unwrap();
        let start = ALLOCS.load(Ordering::SeqCst);
        assert_eq!(
            start > made,
            policy.heap_bytes() > 0,
            "{p:?}: Policy::new allocated {} times, heap_bytes {}",
            start - made,
            policy.heap_bytes()
        );
        for s in &inputs {
            policy.step(s, None).unwrap();
            policy.step_report(s, None).unwrap();
        }
        policy.step(&nasty, None).unwrap();
        let _ = policy.step(&nasty[..10], None);
        policy.step_laser(&laser, None).unwrap();
        policy.imagine(&mut imagined).unwrap();
        policy.reset();
        let end = ALLOCS.load(Ordering::SeqCst);
        assert_eq!(
            end,
            start,
            "{arch:?} {p:?}: a step allocated {} times",
            end - start
        );
    }
}
