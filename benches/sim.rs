//! Simulator throughput: LiDAR scans per second on Complex (single thread), env steps per
//! second for one env and for a VecEnv of 16 (rayon, all cores).
//!
//! Run: `cargo bench --bench sim` (add `-- --measurement-time 3` for a short run).
//! Scans are cast from a fixed set of random free poses, so the figure averages over rooms
//! and corridors rather than one lucky spot.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vxs_sim::{BuiltinEnv, Env, EnvConfig, Pose, VecEnv, World};

fn poses(world: &Arc<World>, n: usize) -> Vec<Pose> {
    let mut env = Env::new(Arc::clone(world), EnvConfig::default()).unwrap();
    (0..n as u64)
        .map(|s| {
            env.reset(s).unwrap();
            env.pose()
        })
        .collect()
}

/// CPU time (s) this thread has used, from /proc (Linux); None elsewhere. On a shared
/// machine wall-clock figures include time spent waiting for a core, CPU time does not.
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime) are 11 and 12 after the command name.
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Prints operations per CPU-second of `f` run `n` times.
fn cpu_rate(label: &str, n: usize, mut f: impl FnMut(usize)) {
    let (Some(t0), w0) = (thread_cpu_seconds(), std::time::Instant::now()) else {
        return;
    };
    for i in 0..n {
        f(i);
    }
    let (t1, w1) = (thread_cpu_seconds().unwrap(), w0.elapsed().as_secs_f64());
    println!(
        "{label}: {:.0} per CPU-second ({:.0} per wall-second, {n} runs)",
        n as f64 / (t1 - t0).max(0.01),
        n as f64 / w1
    );
}

fn bench(c: &mut Criterion) {
    let map = Arc::new(BuiltinEnv::Complex.load_map().unwrap());
    let world = Arc::new(World::new(map, 0.5).unwrap());
    let ps = poses(&world, 64);

    let mut out = [0.0; 360];
    cpu_rate("cpu-time scan_360 (complex)", 20_000, |i| {
        world.lidar().scan(&ps[i % ps.len()], &[], &mut out);
        black_box(&out);
    });
    let mut ex = world.new_explored();
    let skip = [false; 360];
    cpu_rate(
        "cpu-time scan_360_with_explored_grid (complex)",
        20_000,
        |i| {
            if i % 1000 == 0 {
                ex.clear();
            }
            black_box(
                world
                    .lidar()
                    .scan_explore(&ps[i % ps.len()], &[], &skip, &mut ex, &mut out),
            );
        },
    );
    let mut env = Env::new(Arc::clone(&world), EnvConfig::default()).unwrap();
    env.reset(0).unwrap();
    cpu_rate("cpu-time env_1 steps (complex)", 20_000, |i| {
        let s = env.step([0.3, 0.2]).unwrap();
        if s.terminated || s.truncated {
            env.reset(i as u64).unwrap();
        }
    });

    let mut g = c.benchmark_group("lidar_complex");
    g.throughput(Throughput::Elements(1));
    g.bench_function("scan_360", |b| {
        let mut out = [0.0; 360];
        let mut k = 0;
        b.iter(|| {
            let p = ps[k % ps.len()];
            k += 1;
            world.lidar().scan(&p, &[], &mut out);
            black_box(&out);
        })
    });
    g.bench_function("scan_360_with_explored_grid", |b| {
        let mut out = [0.0; 360];
        let mut ex = world.new_explored();
        let skip = [false; 360];
        let mut k = 0;
        b.iter(|| {
            let p = ps[k % ps.len()];
            k += 1;
            if k % 1000 == 0 {
                ex.clear();
            }
            black_box(
                world
                    .lidar()
                    .scan_explore(&p, &[], &skip, &mut ex, &mut out),
            );
        })
    });
    g.finish();

    let mut g = c.benchmark_group("env_steps");
    g.throughput(Throughput::Elements(1));
    g.bench_function("env_1", |b| {
        let mut env = Env::new(Arc::clone(&world), EnvConfig::default()).unwrap();
        let mut seed = 0;
        env.reset(seed).unwrap();
        b.iter(|| {
            let s = env.step([0.3, 0.2]).unwrap();
            if s.terminated || s.truncated {
                seed += 1;
                env.reset(seed).unwrap();
            }
            black_box(s.reward);
        })
    });
    g.throughput(Throughput::Elements(16));
    g.bench_function("vec_env_16", |b| {
        let mut v = VecEnv::new(Arc::clone(&world), EnvConfig::default(), 16).unwrap();
        v.reset(0).unwrap();
        let acts = [[0.3f32, 0.2]; 16];
        b.iter(|| black_box(v.step(&acts).unwrap().reward[0]))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
