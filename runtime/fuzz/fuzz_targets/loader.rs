//! Any byte string: `Model::from_bytes` returns an error or a model that then steps without
//! panicking. Run: `cargo +nightly fuzz run loader` in `runtime/fuzz`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vxs_runtime::{AlignedBytes, Model, Policy};

fuzz_target!(|data: &[u8]| {
    let bytes = AlignedBytes::from_slice(data);
    let Ok(model) = Model::from_bytes(&bytes) else {
        return;
    };
    // Keep the fuzzer fast: skip stepping architectures with huge workspaces.
    if model.workspace_len() > 1 << 22 {
        return;
    }
    let mut ws = vec![0.0f32; model.workspace_len()];
    let Ok(mut p) = Policy::new(&model, &mut ws) else {
        return;
    };
    let scan = vec![1.0; model.arch().beams as usize];
    let _ = p.step_report(&scan, None);
});
