//! Training-op speed: the conv-VAE forward+backward (the design's encoder + mirrored decoder, docs/design.md §5) with
//! plain candle ops vs `vxs_trainer::ops`, plus a per-layer profile, and whole world-model
//! updates (group `wm_update_quick_16x32`, fast vs plain ops).
//!
//! `cargo bench --bench train_ops` first prints a one-shot summary (same weights, one timed
//! run per backend after a warm-up, batch 2500 = 50x50 and 512 = 16x32, FLOPs and fraction
//! of the 2-core FMA peak), ending in a line
//! `train-ops-bench: fast_2500_s=A plain_2500_s=B fast_512_s=C plain_512_s=D speedup_2500=E speedup_512=F`,
//! then runs the criterion groups. `TRAIN_OPS_SUMMARY_ONLY=1` skips criterion,
//! `TRAIN_OPS_SKIP_SUMMARY=1` skips the summary.

use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use criterion::{BenchmarkId, Criterion};
use vxs_trainer::bench::WmBench;
use vxs_trainer::ops::conv_vae::{conv_vae_macs, synthetic_scans, ConvVae, OpsBackend};
use vxs_trainer::ops::{
    conv1d_circular, conv1d_circular_plain, elu, elu_plain, upsample_conv1d_circular,
    upsample_conv1d_circular_plain,
};

/// Assumed peak: 2 cores x 2 FMA pipes x 16 f32 lanes (AVX-512) x 2 FLOP x 2.6 GHz (the
/// clock /proc/cpuinfo reports in this VM; turbo may be higher).
const PEAK_FLOPS: f64 = 2.0 * 2.0 * 16.0 * 2.0 * 2.6e9;

fn time_fb(m: &ConvVae, obs: &Tensor, be: OpsBackend) -> (f64, f32) {
    let t = Instant::now();
    let (loss, grads) = m.forward_backward(obs, be).expect("forward_backward");
    let dt = t.elapsed().as_secs_f64();
    drop(grads);
    (dt, loss)
}

/// FLOPs of one forward+backward per sample: 2 FLOP per MAC, three products per layer,
/// except the first layer's input gradient (the observation needs none).
fn flops_per_sample() -> f64 {
    let macs = conv_vae_macs();
    let total: u64 = macs.iter().map(|(_, m)| 3 * m).sum::<u64>() - macs[0].1;
    2.0 * total as f64
}

fn rand_var(shape: &[usize], seed: u64) -> Var {
    let n: usize = shape.iter().product();
    let mut s = seed;
    let v: Vec<f32> = (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect();
    Var::from_tensor(&Tensor::from_vec(v, shape, &Device::Cpu).unwrap()).unwrap()
}

type Layer = (&'static str, [usize; 5], usize, bool);

/// `(name, [c_in, l_in, c_out, k, _], stride or up factor, is_upsample)`.
const LAYERS: [Layer; 6] = [
    ("enc conv1 1->32 k5 s2", [1, 360, 32, 5, 0], 2, false),
    ("enc conv2 32->64 k5 s2", [32, 180, 64, 5, 0], 2, false),
    ("enc conv3 64->128 k3", [64, 90, 128, 3, 0], 1, false),
    ("dec conv1 128->64 k3", [128, 90, 64, 3, 0], 1, false),
    ("dec up2+conv 64->32 k5", [64, 90, 32, 5, 0], 2, true),
    ("dec up2+conv 32->1 k5", [32, 180, 1, 5, 0], 2, true),
];

/// Forward+backward of one conv layer (loss = sum(y * r)), seconds.
fn time_layer(n: usize, layer: &Layer, fast: bool) -> f64 {
    let (_, [c, l, o, k, _], arg, is_up) = *layer;
    let x = rand_var(&[n, c, l], 1);
    let w = rand_var(&[o, c, k], 2);
    let b = rand_var(&[o], 3);
    let f = match (fast, is_up) {
        (true, false) => conv1d_circular,
        (true, true) => upsample_conv1d_circular,
        (false, false) => conv1d_circular_plain,
        (false, true) => upsample_conv1d_circular_plain,
    };
    let run = || {
        let t = Instant::now();
        let y = f(x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), arg).unwrap();
        let r = y.ones_like().unwrap();
        let g = (y * r).unwrap().sum_all().unwrap().backward().unwrap();
        drop(g);
        t.elapsed().as_secs_f64()
    };
    run();
    run()
}

fn time_elu(n: usize, fast: bool) -> f64 {
    let x = rand_var(&[n, 32, 180], 4);
    let run = || {
        let t = Instant::now();
        let y = if fast {
            elu(x.as_tensor(), 1.0)
        } else {
            elu_plain(x.as_tensor(), 1.0)
        }
        .unwrap();
        drop(y.sum_all().unwrap().backward().unwrap());
        t.elapsed().as_secs_f64()
    };
    run();
    run()
}

fn summary() {
    let m = ConvVae::new(0).unwrap();
    let fps = flops_per_sample();
    println!(
        "conv-VAE forward+backward: {:.1} MFLOP per sample; assumed 2-core peak {:.0} GFLOP/s; rayon threads {}",
        fps / 1e6,
        PEAK_FLOPS / 1e9,
        rayon::current_num_threads()
    );
    let mut line = Vec::new();
    let mut speedups = Vec::new();
    for n in [2500usize, 512] {
        let obs = synthetic_scans(n, 7).unwrap();
        // Warm-up both (allocator, page faults), then one timed run each.
        time_fb(&m, &obs, OpsBackend::Fast);
        let (tf, lf) = time_fb(&m, &obs, OpsBackend::Fast);
        time_fb(&m, &obs, OpsBackend::Plain);
        let (tp, lp) = time_fb(&m, &obs, OpsBackend::Plain);
        let gf = fps * n as f64 / tf;
        println!(
            "batch {n}: fast {tf:.3} s ({:.1} GFLOP/s, {:.1}% of peak), plain {tp:.3} s, plain/fast {:.2}x, loss fast {lf:.6} plain {lp:.6}",
            gf / 1e9,
            100.0 * gf / PEAK_FLOPS,
            tp / tf
        );
        line.push(format!("fast_{n}_s={tf:.3} plain_{n}_s={tp:.3}"));
        speedups.push(format!("speedup_{n}={:.2}", tp / tf));
    }
    println!("per-layer forward+backward at batch 2500 (plain -> fast):");
    for layer in &LAYERS {
        let (tp, tf) = (
            time_layer(2500, layer, false),
            time_layer(2500, layer, true),
        );
        println!(
            "  {:<26} {tp:7.3} s -> {tf:7.3} s ({:.1}x)",
            layer.0,
            tp / tf
        );
    }
    let (tp, tf) = (time_elu(2500, false), time_elu(2500, true));
    println!(
        "  {:<26} {tp:7.3} s -> {tf:7.3} s ({:.1}x)",
        "elu [2500,32,180]",
        tp / tf
    );
    println!("train-ops-bench: {} {}", line.join(" "), speedups.join(" "));
}

fn criterion_benches(c: &mut Criterion) {
    let m = ConvVae::new(0).unwrap();
    let mut g = c.benchmark_group("conv_vae_fwd_bwd");
    g.sample_size(10);
    for (n, backends) in [
        (512usize, &[OpsBackend::Fast, OpsBackend::Plain][..]),
        (2500, &[OpsBackend::Fast][..]),
    ] {
        let obs = synthetic_scans(n, 7).unwrap();
        for &be in backends {
            g.bench_with_input(BenchmarkId::new(format!("{be:?}"), n), &obs, |bch, obs| {
                bch.iter(|| m.forward_backward(obs, be).unwrap().0)
            });
        }
    }
    g.finish();
}

/// Whole world-model updates (the `quick` preset's model, 16 x 32), as `vxs bench train`
/// measures them.
fn wm_update_benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("wm_update_quick_16x32");
    g.sample_size(10);
    for op in ["fast", "plain"] {
        let mut b = WmBench::new("quick", op, 16, 32).unwrap();
        b.update().unwrap();
        g.bench_function(op, |bch| bch.iter(|| b.update().unwrap().1));
    }
    g.finish();
}

// The same allocator and thread settings as the `vxs` binary (see its main).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    vxs_trainer::tuning::configure_threads();
    vxs_trainer::tuning::configure_allocator();
    if std::env::var_os("TRAIN_OPS_SKIP_SUMMARY").is_none() {
        summary();
    }
    if std::env::var_os("TRAIN_OPS_SUMMARY_ONLY").is_none() {
        let mut c = Criterion::default().configure_from_args();
        criterion_benches(&mut c);
        wm_update_benches(&mut c);
        c.final_summary();
    }
}
