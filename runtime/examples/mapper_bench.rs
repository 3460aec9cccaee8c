//! Wall time and work of `Mapper::update + Mapper::features` on the host.
//!
//! `cargo run --release -p vxs-runtime --example mapper_bench [typical|worst|flood] [iters]`
//! prints the mean time per step and the work counters; with a scenario argument it runs
//! only that scenario (for `perf stat -e instructions`).

use std::time::Instant;
use vxs_runtime::mapper::{Mapper, Pose2, MEM_BYTES};

const N: usize = 360;

/// Ranges from `(x, y, yaw)` to the walls of a 6 m x 4 m room with a 1 m door, 5 m max.
fn room_scan(x: f32, y: f32, yaw: f32, out: &mut [f32; N]) {
    for (i, o) in out.iter_mut().enumerate() {
        let a = yaw + i as f32 * std::f32::consts::TAU / N as f32;
        let (dx, dy) = (a.cos(), a.sin());
        let mut t = f32::INFINITY;
        let mut wall = |c: f32, p: f32, d: f32, q: f32, e: f32, lo: f32, hi: f32| {
            if d.abs() > 1e-9 {
                let s = (c - p) / d;
                let h = q + s * e;
                if s > 0.0 && h >= lo && h <= hi {
                    t = t.min(s);
                }
            }
        };
        wall(-3.05, x, dx, y, dy, -2.05, 2.05);
        wall(3.05, x, dx, y, dy, -2.05, -0.5);
        wall(3.05, x, dx, y, dy, 0.5, 2.05);
        wall(-2.05, y, dy, x, dx, -3.05, 3.05);
        wall(2.05, y, dy, x, dx, -3.05, 3.05);
        *o = if t < 5.0 { t } else { f32::INFINITY };
    }
}

fn run(name: &str, iters: usize) {
    let mut m = Mapper::new(vec![0u8; MEM_BYTES]).expect("memory");
    let mut scan = [0f32; N];
    let (mut unknown, mut frontier) = ([0f32; N], [0f32; N]);
    let flood = name == "flood";
    let worst = name == "worst" || flood;
    let max_range = if worst { 12.0 } else { 5.0 };
    let mut times = Vec::with_capacity(iters);
    let mut found = 0usize;
    let mut work = [0u64; 4];
    for k in 0..iters {
        // A slow circle inside the room (typical); standing still in open space (worst:
        // every ray runs its full 12 m and the search floods a 12 m disc).
        let s = k as f32 * 0.01;
        let pose = if flood {
            // Circling 2 m around the origin: the known area grows to the whole window, so
            // the search floods nearly every block before reaching the window's edge.
            let a = k as f32 * 0.4;
            Pose2 {
                x: 2.0 * a.cos(),
                y: 2.0 * a.sin(),
                yaw: a,
            }
        } else if worst {
            Pose2 {
                x: 0.05,
                y: 0.05,
                yaw: s,
            }
        } else {
            Pose2 {
                x: 1.5 * s.cos(),
                y: 1.0 * s.sin(),
                yaw: s + 1.57,
            }
        };
        if worst {
            scan.fill(f32::INFINITY);
        } else {
            room_scan(pose.x, pose.y, pose.yaw, &mut scan);
        }
        let t0 = Instant::now();
        m.update(&scan, pose, max_range);
        let f = m.features(pose, &mut unknown, &mut frontier);
        let ns = t0.elapsed().as_nanos();
        std::hint::black_box((&unknown, &frontier));
        times.push(ns);
        found += usize::from(f.is_some());
        let w = m.work();
        work[0] += u64::from(w.update_cells);
        work[1] += u64::from(w.feature_cells);
        work[2] += u64::from(w.search_blocks);
        work[3] += u64::from(w.cleared_cells);
    }
    let it = iters.max(1) as u64;
    times.sort_unstable();
    // Min and median: the host may be busy; the max says more about the scheduler.
    let us = |q: usize| times.get(q).map_or(0.0, |&t| t as f64 / 1e3);
    println!(
        "{name}: {:.1} us min, {:.1} us median, {:.1} us max per update+features; per step: \
         {} update cells, {} feature cells, {} search blocks, {} cleared cells; \
         frontier found {found}/{iters}",
        us(0),
        us(times.len() / 2),
        us(times.len().saturating_sub(1)),
        work[0] / it,
        work[1] / it,
        work[2] / it,
        work[3] / it,
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let iters = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    match args.get(1).map(String::as_str) {
        Some(s) => run(s, iters),
        None => {
            run("typical", iters);
            run("worst", iters);
            run("flood", iters);
        }
    }
}
