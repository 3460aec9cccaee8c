//! Reference for `scripts/node-test`: steps the runtime on CDR messages, without DDS.
//!
//! `step_cdr MODEL FILE`: FILE has one message per line, `scan HEX` or `odom HEX` (the
//! serialised LaserScan / Odometry, encapsulation header included). Every scan is one
//! step with the latest odometry (as `vxs-node` does when scans come at most at its
//! rate); each step prints `v w` as the hexadecimal bits of the two f32 values.
use std::process::ExitCode;

use vxs_ros::{cdr, convert};
use vxs_runtime::{AlignedBytes, Model, Policy, Pose2};

fn hex(s: &str) -> Result<Vec<u8>, String> {
    if !s.len().is_multiple_of(2) {
        return Err("odd number of hex digits".into());
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).map_err(|e| e.to_string()))
        .collect()
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let [_, model, input] = args.as_slice() else {
        return Err("usage: step_cdr MODEL.vxs MESSAGES.txt".into());
    };
    let bytes = AlignedBytes::from(std::fs::read(model).map_err(|e| format!("{model}: {e}"))?);
    let model = Model::from_bytes(bytes.as_bytes()).map_err(|e| e.to_string())?;
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(input).map_err(|e| format!("{input}: {e}"))?;
    let mut pose: Option<Pose2> = None;
    for (n, line) in text.lines().enumerate() {
        let at = |e: String| format!("{input}:{}: {e}", n + 1);
        let Some((kind, data)) = line.split_once(' ') else {
            continue;
        };
        let data = hex(data.trim()).map_err(at)?;
        match kind {
            "odom" => {
                let o = cdr::decode_odometry(&data).map_err(|e| at(e.to_string()))?;
                pose = Some(convert::pose(&o).map_err(|e| at(e.to_string()))?);
            }
            "scan" => {
                let m = cdr::decode_laser_scan(&data).map_err(|e| at(e.to_string()))?;
                let s = convert::laser_scan(&m, 0.0).map_err(|e| at(e.to_string()))?;
                let a = policy
                    .step_laser(&s, pose.as_ref())
                    .map_err(|e| at(e.to_string()))?;
                println!("{:08x} {:08x}", a.v.to_bits(), a.w.to_bits());
            }
            other => return Err(at(format!("unknown message kind {other:?}"))),
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("step_cdr: {e}");
            ExitCode::FAILURE
        }
    }
}
