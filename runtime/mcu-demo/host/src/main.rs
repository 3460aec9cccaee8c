//! Writes what the MCU demo firmware embeds, computed on the host by the same runtime:
//!
//! - `model.vxs`: the paper-size network (`Arch::PAPER`, no optional heads) from seeded random
//!   weights, written by the runtime's `ModelWriter` at the requested precision;
//! - `scans.bin`: a fixed sequence of 360-beam scans (f32 little-endian, metres) from a robot
//!   driving through a rectangular room, with REP 117 specials (NaN, +inf) mixed in;
//! - `actions.bin`: the host policy's normalised action `[a0, a1]` for each scan (f32 LE);
//! - `sizes.txt`: model file sizes of the paper network at f32 / int8 / int4 / int4g64, with and
//!   without the optional heads (for the flash budget in docs/mcu.md).
//!
//! Usage: `vxs-mcu-host OUT_DIR [--precision int8|int4|int4g64|f32] [--steps N] [--seed S]`

use std::{env, fs, path::PathBuf, process::ExitCode};
use vxs_runtime::{writer::ModelWriter, Arch, Heads, Model, Policy, Precision};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vxs-mcu-host: {e}");
            ExitCode::FAILURE
        }
    }
}

struct Args {
    out: PathBuf,
    precision: Precision,
    steps: usize,
    seed: u64,
}

fn parse_args() -> Result<Args, String> {
    let mut it = env::args().skip(1);
    let out = it.next().ok_or("missing OUT_DIR")?.into();
    let mut a = Args {
        out,
        precision: Precision::Int8,
        steps: 8,
        seed: 7,
    };
    while let Some(flag) = it.next() {
        let val = it.next().ok_or(format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--precision" => a.precision = parse_precision(&val)?,
            "--steps" => a.steps = val.parse().map_err(|e| format!("--steps: {e}"))?,
            "--seed" => a.seed = val.parse().map_err(|e| format!("--seed: {e}"))?,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if a.steps == 0 {
        return Err("--steps must be at least 1".into());
    }
    Ok(a)
}

fn parse_precision(s: &str) -> Result<Precision, String> {
    match s {
        "f32" => Ok(Precision::F32),
        "int8" => Ok(Precision::Int8),
        "int4" => Ok(Precision::Int4),
        "int4g64" => Ok(Precision::Int4G64),
        _ => Err(format!("unknown precision {s} (f32, int8, int4, int4g64)")),
    }
}

fn model_bytes(p: Precision, heads: Heads, seed: u64) -> Result<Vec<u8>, String> {
    let mut w = ModelWriter::random(Arch::PAPER, heads, seed).map_err(|e| e.to_string())?;
    w.set_precision(p);
    w.to_bytes().map_err(|e| e.to_string())
}

/// Ranges from `(x, y)` at heading `theta` inside the room `[0, 6] x [0, 4]` metres, with a
/// square pillar at `[2.5, 3.0] x [1.5, 2.0]`; beyond 5 m the sensor reports +inf, and a
/// few beams per scan are NaN (invalid) or -inf (too close), as REP 117 allows.
fn scan(t: usize, beams: usize) -> Vec<f32> {
    let tf = t as f32;
    let (x, y, theta) = (1.0 + 0.35 * tf, 1.0 + 0.05 * tf, 0.2 * tf);
    let boxes = [(0.0f32, 0.0f32, 6.0f32, 4.0f32), (2.5, 1.5, 3.0, 2.0)];
    (0..beams)
        .map(|i| {
            let ang = theta + (i as f32) * std::f32::consts::TAU / beams as f32;
            let (dx, dy) = (ang.cos(), ang.sin());
            let mut best = f32::INFINITY;
            for &(x0, y0, x1, y1) in &boxes {
                for &(px, py, vertical) in &[
                    (x0, y0, true),
                    (x1, y0, true),
                    (x0, y0, false),
                    (x0, y1, false),
                ] {
                    // Intersect with the line x = px (vertical) or y = py.
                    let d = if vertical {
                        (px - x) / dx
                    } else {
                        (py - y) / dy
                    };
                    if !d.is_finite() || d <= 0.0 {
                        continue;
                    }
                    let (hx, hy) = (x + d * dx, y + d * dy);
                    let on = if vertical {
                        hy >= y0 && hy <= y1
                    } else {
                        hx >= x0 && hx <= x1
                    };
                    if on {
                        best = best.min(d);
                    }
                }
            }
            match (i + t) % 53 {
                0 => f32::NAN,
                17 => f32::NEG_INFINITY,
                _ if best > 5.0 => f32::INFINITY,
                _ => best,
            }
        })
        .collect()
}

fn run() -> Result<(), String> {
    let a = parse_args()?;
    fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let write = |name: &str, bytes: &[u8]| {
        let p = a.out.join(name);
        fs::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))
    };

    let bytes = model_bytes(a.precision, Heads::NONE, a.seed)?;
    write("model.vxs", &bytes)?;

    let model = Model::from_bytes(&bytes).map_err(|e| format!("host load: {e:?}"))?;
    let mut ws = vec![0.0f32; model.workspace_len()];
    let mut policy = Policy::new(&model, &mut ws).map_err(|e| format!("host policy: {e:?}"))?;
    let beams = Arch::PAPER.beams as usize;
    let (mut scans, mut actions) = (Vec::new(), Vec::new());
    for t in 0..a.steps {
        let s = scan(t, beams);
        let act = policy
            .step(&s, None)
            .map_err(|e| format!("host step {t}: {e:?}"))?;
        scans.extend(s.iter().flat_map(|v| v.to_le_bytes()));
        actions.extend(act.normalized.iter().flat_map(|v| v.to_le_bytes()));
    }
    write("scans.bin", &scans)?;
    write("actions.bin", &actions)?;

    let mut sizes = String::new();
    for (pname, p) in [
        ("f32", Precision::F32),
        ("int8", Precision::Int8),
        ("int4", Precision::Int4),
        ("int4g64", Precision::Int4G64),
    ] {
        for (hname, h) in [("policy_only", Heads::NONE), ("all_heads", Heads::ALL)] {
            let n = if p == a.precision && h == Heads::NONE {
                bytes.len()
            } else {
                model_bytes(p, h, a.seed)?.len()
            };
            sizes.push_str(&format!(
                "model_bytes precision={pname} heads={hname} bytes={n}\n"
            ));
        }
    }
    sizes.push_str(&format!(
        "policy macs_per_step={} weight_bytes_per_step={} workspace_f32={}\n",
        model.macs_per_step(),
        model.weight_bytes_per_step(),
        model.workspace_len()
    ));
    write("sizes.txt", sizes.as_bytes())?;
    print!("{sizes}");
    Ok(())
}
