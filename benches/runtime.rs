//! Host step latency of the paper-size policy at f32 / int8 / int4, single thread.
//!
//! Also prints, per precision, the MACs and weight bytes one step touches and a roofline
//! floor: the larger of MACs over the core's peak MAC rate and weight bytes over the memory
//! bandwidth measured here (streaming a buffer of the same size as the weights, i.e. what
//! a step loop sees, and a 256 MiB buffer for DRAM).
//!
//! Run: `cargo bench -p dreamer-vxs --bench runtime` (`VXS_BENCH_PRECISION=int8` runs one
//! precision; `VXS_BENCH_KERNELS=avx2` / `portable` runs those kernels instead of the ones
//! the CPU is detected to run best, e.g. the AVX2 int8 kernel on an AVX-512 VNNI host).

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, Criterion};
use vxs_runtime::{Arch, Heads, Kernels, Model, ModelWriter, Policy, Precision};

/// Peak MACs per cycle assumed for this host's core and the kernels the policy runs: f32
/// with AVX2 + FMA, 2 x 8 FMA per cycle; int8 and int4 through the AVX-512 VNNI kernels,
/// 2 x 64 `VPDPBUSD` MACs per cycle (two 512-bit ports, the most any such core has, so the
/// floor is not flattering); other integer kernels (AVX2 int8 and int4), AVX2's 16-bit
/// multiply-add, 2 x 16 per cycle.
fn peak_macs_per_cycle(p: Precision, k: Kernels) -> f64 {
    let vnni = k == Kernels::Avx512Vnni && p != Precision::F32;
    match p {
        Precision::F32 => 16.0,
        _ if vnni => 128.0,
        _ => 32.0,
    }
}

fn cpu_hz() -> f64 {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("cpu MHz"))
                .and_then(|l| l.split(':').nth(1))
                .and_then(|v| v.trim().parse::<f64>().ok())
        })
        .unwrap_or(2500.0)
        * 1e6
}

/// Read bandwidth in bytes/s streaming `bytes` bytes repeatedly.
fn bandwidth(bytes: usize) -> f64 {
    let buf: Vec<u64> = (0..bytes / 8).map(|i| i as u64).collect();
    let reps = (1usize << 30) / bytes.max(1) + 1;
    let t = Instant::now();
    let mut acc = 0u64;
    for _ in 0..reps {
        acc = acc.wrapping_add(buf.iter().fold(0u64, |a, &b| a ^ b));
    }
    black_box(acc);
    (bytes * reps) as f64 / t.elapsed().as_secs_f64()
}

fn scans(n: usize) -> Vec<Vec<f32>> {
    let mut s = 0x1234_5678u32;
    (0..n)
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

fn bench(c: &mut Criterion) {
    let arch = Arch::PAPER;
    let dram = bandwidth(256 << 20);
    let hz = cpu_hz();
    println!(
        "host: {:.0} MHz, DRAM read bandwidth {:.1} GB/s",
        hz / 1e6,
        dram / 1e9
    );
    let inputs = scans(16);
    for p in bench_precisions() {
        let mut w = ModelWriter::random(arch, Heads::ALL, 7).expect("writer");
        w.set_precision(p);
        let bytes = w.to_aligned().expect("bytes");
        let model = Model::from_bytes(&bytes).expect("model");
        let macs = model.macs_per_step();
        let wbytes = model.weight_bytes_per_step();
        let bw = bandwidth(wbytes);
        let kernels = bench_kernels();
        let t_compute = macs as f64 / (peak_macs_per_cycle(p, kernels) * hz);
        let t_mem = wbytes as f64 / bw;
        let floor = t_compute.max(t_mem);
        let mut ws = vec![0.0f32; model.workspace_len()];
        let mut policy = Policy::with_kernels(&model, &mut ws, kernels).expect("policy");
        let name = format!("step_paper_{p:?}").to_lowercase();
        let mut i = 0;
        c.bench_function(&name, |b| {
            b.iter(|| {
                i = (i + 1) % inputs.len();
                black_box(policy.step(black_box(&inputs[i]), None).ok())
            })
        });
        // A direct timing for the summary line (criterion prints its own estimate above).
        // Mean over n steps, and the fastest single step: on a shared machine the minimum is
        // the figure least disturbed by other jobs.
        let n = 200;
        let mut best = f64::INFINITY;
        let t = Instant::now();
        for k in 0..n {
            let t1 = Instant::now();
            black_box(policy.step(&inputs[k % inputs.len()], None).ok());
            best = best.min(t1.elapsed().as_secs_f64());
        }
        let step = t.elapsed().as_secs_f64() / n as f64;
        println!(
            "{name}: kernels={:?} file_bytes={} macs_per_step={macs} weight_bytes_per_step={wbytes} \
             bw_at_weight_size={:.1}GB/s compute_floor={:.1}us memory_floor={:.1}us \
             roofline_floor={:.1}us step={:.1}us ratio_to_floor={:.2} \
             step_min={:.1}us min_ratio_to_compute_floor={:.2}",
            policy.kernels(),
            bytes.len(),
            bw / 1e9,
            t_compute * 1e6,
            t_mem * 1e6,
            floor * 1e6,
            step * 1e6,
            step / floor,
            best * 1e6,
            best / t_compute
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}

/// Precisions to run; `VXS_BENCH_PRECISION=int8` restricts to one.
fn bench_precisions() -> Vec<Precision> {
    let all = [
        Precision::F32,
        Precision::Int8,
        Precision::Int4,
        Precision::Int4G64,
    ];
    match std::env::var("VXS_BENCH_PRECISION") {
        Ok(p) => all
            .into_iter()
            .filter(|x| format!("{x:?}").eq_ignore_ascii_case(&p))
            .collect(),
        Err(_) => all.to_vec(),
    }
}

/// The kernels to run: `VXS_BENCH_KERNELS` (`portable`, `avx2`, `avx512vnni`, `neon`,
/// `neondot`), else the detected ones.
fn bench_kernels() -> Kernels {
    match std::env::var("VXS_BENCH_KERNELS").as_deref() {
        Ok("portable") => Kernels::Portable,
        Ok("avx2") => Kernels::Avx2,
        Ok("avx512vnni") => Kernels::Avx512Vnni,
        Ok("neon") => Kernels::Neon,
        Ok("neondot") => Kernels::NeonDot,
        _ => Kernels::detect(),
    }
}
