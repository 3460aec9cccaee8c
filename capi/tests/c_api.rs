//! A C program (`tests/c/step.c`) compiled with `cc` against `libvxs.a` and against
//! `libvxs.so` steps a scan-only and a map-input model and prints every action's bits; they
//! must equal the Rust runtime's `Policy::step_laser` on the same scans, bit for bit.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

const SEED: u32 = 12345;
const STEPS: u32 = 24;

fn include_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("include")
}

fn source() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/c/step.c")
}

fn run_checked(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e} (is a C compiler `cc` installed?)"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Compiles step.c; `shared` links `-lvxs` from the shared library, otherwise `libvxs.a`.
fn build(shared: bool) -> PathBuf {
    let lib = lib_dir();
    let exe = scratch("c").join(if shared { "step-shared" } else { "step-static" });
    let mut cmd = Command::new("cc");
    cmd.args([
        "-std=c99",
        "-O2",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-ffp-contract=off",
    ])
    .arg("-I")
    .arg(include_dir())
    .arg(source())
    .arg("-o")
    .arg(&exe);
    if shared {
        let so = lib.join("libvxs.so");
        assert!(so.exists(), "{} missing", so.display());
        cmd.arg(format!("-L{}", lib.display()))
            .arg(format!("-Wl,-rpath,{}", lib.display()))
            .arg("-lvxs");
    } else {
        let a = lib.join("libvxs.a");
        assert!(a.exists(), "{} missing", a.display());
        cmd.arg(a).args(["-lpthread", "-ldl", "-lm"]);
    }
    run_checked(&mut cmd);
    exe
}

fn check(exe: &Path, model: &Path, with_pose: bool) {
    let out = run_checked(
        Command::new(exe)
            .arg(model)
            .arg(SEED.to_string())
            .arg(STEPS.to_string())
            .arg(if with_pose { "1" } else { "0" }),
    );
    assert!(out.contains(&format!("done steps={STEPS}")), "{out}");
    let bytes = read_aligned(model);
    let want = expected_lines(&bytes, SEED, STEPS, with_pose);
    assert_eq!(
        step_lines(&out),
        want,
        "{} with_pose={with_pose}",
        model.display()
    );
}

#[test]
fn c_program_matches_rust_bit_for_bit() {
    for shared in [false, true] {
        let exe = build(shared);
        // Scan-only: the pose is ignored, so both give the same actions.
        check(&exe, &scan_model_path(), true);
        check(&exe, &scan_model_path(), false);
        // Map input: the mapper runs inside the step; without a pose every step is
        // VXS_ERR_POSE_REQUIRED with a {0, 0} action.
        check(&exe, &map_model_path(), true);
        check(&exe, &map_model_path(), false);
    }
}

#[test]
#[ignore = "rewrites tests/data/tiny-map-int8.vxs"]
fn write_map_fixture() {
    let p = map_model_path();
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, make_map_model()).unwrap();
}
