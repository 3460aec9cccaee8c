//! Any scan (raw f32 bit patterns, any length) and any LaserScan through a fixed TINY int8
//! policy: never a panic, and accepted 360-beam scans always give finite, in-range actions.
//! Run: `cargo +nightly fuzz run step` in `runtime/fuzz`.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use vxs_runtime::{AlignedBytes, Arch, Heads, Imagined, LaserScan, Model, ModelWriter, Policy, Precision};

fn model_bytes() -> &'static AlignedBytes {
    static BYTES: OnceLock<AlignedBytes> = OnceLock::new();
    BYTES.get_or_init(|| {
        let mut w = ModelWriter::random(Arch::TINY, Heads::ALL, 1).expect("writer");
        w.set_precision(Precision::Int8);
        w.to_aligned().expect("bytes")
    })
}

fuzz_target!(|data: &[u8]| {
    let model = Model::from_bytes(model_bytes()).expect("valid model");
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut p = Policy::new(&model, &mut ws).expect("policy");
    let vals: Vec<f32> = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Ok(a) = p.step(&vals, None) {
        assert!(a.normalized.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
    }
    if vals.len() >= 4 {
        let scan = LaserScan {
            angle_min: vals[0],
            angle_increment: vals[1],
            range_min: vals[2],
            range_max: vals[3],
            ranges: &vals[4..],
        };
        let _ = p.step_laser(&scan, None);
    }
    let mut out = [Imagined::default(); 3];
    let _ = p.imagine(&mut out);
});
