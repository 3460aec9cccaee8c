//! Simulator throughput: LiDAR scans per second on Complex (single thread), env steps per
//! second for one env and for a VecEnv of 16 (rayon, all cores).
//!
//! Run: `cargo bench --bench sim` (add `-- --measurement-time 3` for a short run).
//! Scans are cast from a fixed set of random free poses, so the figure averages over rooms
//! and corridors rather than one lucky spot.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vxs_trainer::sim::{BuiltinEnv, Env, EnvConfig, Pose, VecEnv, World};

fn poses(world: &Arc<World>, n: usize) -> Vec<Pose> {
    let mut env = Env::new(Arc::clone(world), EnvConfig::default()).unwrap();
    (0..n as u64)
        .map(|s| {
            env.reset(s).unwrap();
            env.pose()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let map = Arc::new(BuiltinEnv::Complex.load_map().unwrap());
    let world = Arc::new(World::new(map, 0.5).unwrap());
    let ps = poses(&world, 64);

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
