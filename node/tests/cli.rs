//! `vxs-node` refuses bad input with a clear message before it touches the network.

use std::process::Command;

const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/complex-quick-int8.vxs"
);

fn fails_with(args: &[&str], env: &[(&str, &str)], want: &str) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vxs-node"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(err.contains(want), "{args:?}: expected `{want}` in\n{err}");
}

#[test]
fn bad_flags_files_and_domain_are_errors() {
    fails_with(&["--model", "/nonexistent.vxs"], &[], "/nonexistent.vxs");
    fails_with(
        &["--model", MODEL, "--rate", "0"],
        &[],
        "--rate must be > 0",
    );
    fails_with(
        &["--model", MODEL, "--watchdog-s", "0"],
        &[],
        "--watchdog-s must be > 0",
    );
    fails_with(
        &["--model", MODEL, "--laser-yaw", "nan"],
        &[],
        "--laser-yaw must be finite",
    );
    fails_with(
        &["--model", MODEL],
        &[("ROS_DOMAIN_ID", "abc")],
        "ROS_DOMAIN_ID",
    );
    fails_with(&["--model", MODEL], &[("ROS_DOMAIN_ID", "300")], "0..=232");
    // Not a model file: the runtime's reason.
    let not_a_model = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/cli.rs");
    fails_with(&["--model", not_a_model], &[], "not a valid model");
}
