//! The paper-size policy step of `benches/runtime.rs` (the same seeded weights and scans),
//! for comparing the runtime against another inference engine (`scripts/runtime-vs-ort`).
//!
//! `cargo run --release -p vxs-runtime --example step_timing -- dump DIR` writes into `DIR`:
//! - `weights.bin`: every tensor of the f32 model in PyTorch layout (`docs/tensor-names.md`),
//!   little-endian f32, one after another; `weights.txt`: one line per tensor, `name offset
//!   shape...` (offset in f32 values);
//! - `scans.bin`: the bench's 16 scans of 360 ranges (m);
//! - `steps.bin`: f32, per precision (f32, int8, int4, int4g64 in that order) and step
//!   (`2 * 16` steps from `h = 0`, scan `k mod 16`), the normalised action (2 values)
//!   followed by the next `h` (deter values).
//!
//! `... --example step_timing -- time N` times `N` single steps per precision (after a
//! warm-up of `N / 4`) and prints one line per precision, `PREC median_us=M min_us=L`;
//! `... -- time N PREC` (`f32`, `int8`, `int4`, `int4g64`) times that precision only (for
//! profiling one precision's step).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Instant;

use vxs_runtime::{tensor_specs, Arch, Heads, Model, ModelWriter, Policy, Precision};

const SCANS: usize = 16;
const PRECISIONS: [Precision; 4] = [
    Precision::F32,
    Precision::Int8,
    Precision::Int4,
    Precision::Int4G64,
];

/// The bench's scans (`benches/runtime.rs`): uniform ranges in `[0, 6)` m.
fn scans() -> Vec<Vec<f32>> {
    let mut s = 0x1234_5678u32;
    (0..SCANS)
        .map(|_| {
            (0..360)
                .map(|_| {
                    s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (s >> 8) as f32 / (1u32 << 24) as f32 * 6.0
                })
                .collect()
        })
        .collect()
}

/// The bench's model: paper size, every head, seed 7.
fn writer() -> ModelWriter {
    ModelWriter::random(Arch::PAPER, Heads::ALL, 7).expect("writer")
}

fn write_f32s(out: &mut impl Write, v: &[f32]) -> std::io::Result<()> {
    for x in v {
        out.write_all(&x.to_le_bytes())?;
    }
    Ok(())
}

fn dump(dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let w = writer();
    let mut bin = BufWriter::new(File::create(dir.join("weights.bin"))?);
    let mut txt = BufWriter::new(File::create(dir.join("weights.txt"))?);
    let mut offset = 0usize;
    for (name, shape) in tensor_specs(w.arch(), w.heads()) {
        let data = w.tensor(&name).expect("random writer holds every tensor");
        let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        writeln!(txt, "{name} {offset} {}", dims.join(" "))?;
        write_f32s(&mut bin, data)?;
        offset += data.len();
    }
    bin.flush()?;
    txt.flush()?;
    let inputs = scans();
    let mut s = BufWriter::new(File::create(dir.join("scans.bin"))?);
    for scan in &inputs {
        write_f32s(&mut s, scan)?;
    }
    s.flush()?;
    let mut steps = BufWriter::new(File::create(dir.join("steps.bin"))?);
    for p in PRECISIONS {
        let mut w = writer();
        w.set_precision(p);
        let bytes = w.to_aligned().expect("bytes");
        let model = Model::from_bytes(&bytes).expect("model");
        let mut ws = vec![0.0f32; model.workspace_len()];
        let mut policy = Policy::new(&model, &mut ws).expect("policy");
        for k in 0..2 * SCANS {
            let a = policy.step(&inputs[k % SCANS], None).expect("step");
            write_f32s(&mut steps, &a.normalized)?;
            write_f32s(&mut steps, policy.deter())?;
        }
    }
    steps.flush()
}

fn time(n: usize, only: Option<&str>) {
    let inputs = scans();
    let name = |p: Precision| format!("{p:?}").to_lowercase();
    for p in PRECISIONS {
        if only.is_some_and(|o| o != name(p)) {
            continue;
        }
        let mut w = writer();
        w.set_precision(p);
        let bytes = w.to_aligned().expect("bytes");
        let model = Model::from_bytes(&bytes).expect("model");
        let mut ws = vec![0.0f32; model.workspace_len()];
        let mut policy = Policy::new(&model, &mut ws).expect("policy");
        for k in 0..n / 4 {
            std::hint::black_box(policy.step(&inputs[k % SCANS], None).ok());
        }
        let mut us: Vec<f64> = (0..n)
            .map(|k| {
                let t = Instant::now();
                std::hint::black_box(
                    policy
                        .step(std::hint::black_box(&inputs[k % SCANS]), None)
                        .ok(),
                );
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        us.sort_by(f64::total_cmp);
        let median = if us.is_empty() {
            f64::NAN
        } else {
            us[us.len() / 2]
        };
        let min = us.first().copied().unwrap_or(f64::NAN);
        println!(
            "{} median_us={median:.2} min_us={min:.2} kernels={:?} heap_bytes={}",
            name(p),
            policy.kernels(),
            policy.heap_bytes()
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["dump", dir] => dump(Path::new(dir)).expect("writing the dump"),
        ["time", n] => time(n.parse().expect("N: a step count"), None),
        ["time", n, p] => time(n.parse().expect("N: a step count"), Some(p)),
        _ => {
            eprintln!("usage: step_timing dump DIR | step_timing time N [f32|int8|int4|int4g64]");
            std::process::exit(2);
        }
    }
}
