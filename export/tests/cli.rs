//! The `vxs-export` binary: exit status and messages for good and bad input.

#[path = "../../tests/export_support/mod.rs"]
mod export_support;

use export_support::{tiny_checkpoint, tmpdir};
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vxs-export"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn export_inspect_compare_and_clear_failures() {
    let dir = tmpdir("cli");
    let ck = dir.join("ck");
    tiny_checkpoint(&ck, 2, true, |_| {});
    let out = dir.join("policy.vxs");
    let (cks, outs) = (ck.to_str().unwrap(), out.to_str().unwrap());
    let o = run(&[
        "--checkpoint",
        cks,
        "--precision",
        "int8",
        "--out",
        outs,
        "--calibration",
        "2",
        "--calibration-steps",
        "30",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    for want in [
        "bytes",
        "MCU estimate",
        "rel RMS",
        "action error",
        "drift",
        "enc.conv0.weight: f32",
    ] {
        assert!(t.contains(want), "missing `{want}` in\n{t}");
    }

    let o = run(&["inspect", outs]);
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("CRC-32") && t.contains("enc.fc.weight") && t.contains("int8"),
        "{t}"
    );

    let o = run(&[
        "compare",
        "--checkpoint",
        cks,
        "--env",
        "complex",
        "--episodes",
        "2",
        "--max-steps",
        "20",
        "--precisions",
        "int8",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("int8-file"), "{}", text(&o));

    // Damaged file: non-zero exit naming the CRC.
    let mut b = std::fs::read(&out).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x01;
    let bad = dir.join("bad.vxs");
    std::fs::write(&bad, &b).unwrap();
    let o = run(&["inspect", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("CRC-32 mismatch"), "{}", text(&o));

    // Missing checkpoint, unsupported architecture, bad precision.
    let none = dir.join("none");
    let o = run(&["--checkpoint", none.to_str().unwrap(), "--out", outs]);
    assert!(!o.status.success());
    assert!(text(&o).contains("no checkpoint"), "{}", text(&o));
    let nr = dir.join("nr");
    tiny_checkpoint(&nr, 1, true, |c| c.world_model.no_recurrent = true);
    let o = run(&["--checkpoint", nr.to_str().unwrap(), "--out", outs]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("unsupported architecture"),
        "{}",
        text(&o)
    );
    let o = run(&["--checkpoint", cks, "--out", outs, "--precision", "int2"]);
    assert!(!o.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn calibration_scans_from_a_ros2_bag() {
    let dir = tmpdir("cli-mcap");
    let ck = dir.join("ck");
    tiny_checkpoint(&ck, 2, true, |_| {});
    let out = dir.join("policy.vxs");
    let bag = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../trainer/tests/data/room.mcap"
    );
    let source = format!("mcap:{bag}");
    let (cks, outs) = (ck.to_str().unwrap(), out.to_str().unwrap());
    let args = |src: &str| {
        vec![
            "--checkpoint".to_string(),
            cks.into(),
            "--out".into(),
            outs.into(),
            "--calibration".into(),
            "3".into(),
            "--calibration-steps".into(),
            "20".into(),
            "--calibration-source".into(),
            src.into(),
        ]
    };
    let a = args(&source);
    let o = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o));
    // The bag's 30 scans (360, 720 and 1081 beams) in sequences of 20: 20 + 10.
    let t = text(&o);
    assert!(
        t.contains("on 2 sequences, 30 steps"),
        "calibration from the bag:\n{t}"
    );
    let mut a = args(&source);
    a.extend(["--calibration-topic".to_string(), "/odom".to_string()]);
    let o = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!o.status.success());
    assert!(text(&o).contains("/odom"), "{}", text(&o));
    let a = args("mcap:/nonexistent.mcap");
    let o = run(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(!o.status.success());
    assert!(text(&o).contains("/nonexistent.mcap"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
