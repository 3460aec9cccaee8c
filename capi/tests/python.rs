//! The Python binding (`python/vxs.py`, ctypes over `libvxs.so`) steps the scan-only and the
//! map-input model on the seeded scans of `tests/c/step.c` (`python/test_vxs.py`); its actions
//! must equal the Rust runtime's bit for bit. Skipped, with a message, where `python3` is
//! absent.

mod common;

use common::*;
use std::path::Path;
use std::process::Command;

#[test]
fn python_binding_matches_rust_bit_for_bit() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("SKIPPED python_binding_matches_rust_bit_for_bit: python3 is not installed");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/test_vxs.py");
    let lib = lib_dir().join("libvxs.so");
    assert!(lib.exists(), "{} missing", lib.display());
    let (seed, steps) = (777u32, 10u32);
    for (model, with_pose) in [
        (scan_model_path(), false),
        (map_model_path(), true),
        (map_model_path(), false),
    ] {
        let out = Command::new("python3")
            .arg(&script)
            .arg(&lib)
            .arg(&model)
            .arg(seed.to_string())
            .arg(steps.to_string())
            .arg(if with_pose { "1" } else { "0" })
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "test_vxs.py failed ({}):\n{stdout}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("python: ok"), "{stdout}");
        let want = expected_lines(&read_aligned(&model), seed, steps, with_pose);
        assert_eq!(
            step_lines(&stdout),
            want,
            "{} with_pose={with_pose}",
            model.display()
        );
    }
}
