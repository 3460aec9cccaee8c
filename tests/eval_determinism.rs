//! Same seed, same table: `vxs eval` run twice, in two processes, writes byte-identical
//! `metrics.json` (the EQS entropy once summed over a hash map, whose order differs per
//! process).

use clap::Parser;
use std::path::Path;
use std::process::Command;
use vxs_trainer::cli::{run, Cli};

const CHILD: &str = "VXS_EVAL_DETERMINISM_OUT";

fn eval_into(out: &Path) {
    let argv = [
        "vxs",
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
        out.to_str().unwrap(),
    ];
    run(Cli::try_parse_from(argv).unwrap()).unwrap();
}

#[test]
fn eval_metrics_are_byte_identical_across_processes() {
    if let Some(out) = std::env::var_os(CHILD) {
        eval_into(Path::new(&out));
        return;
    }
    let dir = std::env::temp_dir().join(format!("vxs-eval-det-{}", std::process::id()));
    let exe = std::env::current_exe().unwrap();
    let mut files = Vec::new();
    for i in 0..2 {
        let out = dir.join(format!("run{i}"));
        let status = Command::new(&exe)
            .args([
                "eval_metrics_are_byte_identical_across_processes",
                "--exact",
                "--test-threads",
                "1",
            ])
            .env(CHILD, &out)
            .status()
            .unwrap();
        assert!(status.success(), "child {i} failed");
        files.push(std::fs::read(out.join("metrics.json")).unwrap());
    }
    assert!(!files[0].is_empty());
    assert!(
        files[0] == files[1],
        "metrics.json differs between two processes"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
