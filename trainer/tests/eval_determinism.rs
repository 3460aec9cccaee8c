//! Same seed, same table: `vxs eval` run twice, in two processes, writes byte-identical
//! `metrics.json` (the EQS entropy once summed over a hash map, whose order differs per
//! process).

use std::path::Path;
use std::process::Command;

fn eval_into(out: &Path) {
    let status = Command::new(env!("CARGO_BIN_EXE_vxs"))
        .args([
            "eval",
            "--env",
            "complex",
            "--policy",
            "frontier",
            "--episodes",
            "3",
            "--seed",
            "7",
            "--out",
        ])
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success(), "vxs eval into {} failed", out.display());
}

#[test]
fn eval_metrics_are_byte_identical_across_processes() {
    let dir = std::env::temp_dir().join(format!("vxs-eval-det-{}", std::process::id()));
    let mut files = Vec::new();
    for i in 0..2 {
        let out = dir.join(format!("run{i}"));
        eval_into(&out);
        files.push(std::fs::read(out.join("metrics.json")).unwrap());
    }
    assert!(!files[0].is_empty());
    assert!(
        files[0] == files[1],
        "metrics.json differs between two processes"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
