//! World-model update throughput on synthetic data (not a timed test: prints figures).
//!
//! `cargo run --release -p vxs-trainer --example wm_bench -- [paper|tiny] [updates]`
//! Each configuration does one warm-up update, then `updates` timed updates (sample, loss,
//! backward, clip, Adam) with batch x length 16 x 32 and 50 x 50.

use candle_core::Device;
use std::time::Instant;
use vxs_trainer::config::Config;
use vxs_trainer::rng::seeded;
use vxs_trainer::wm::synthetic::SyntheticRoom;
use vxs_trainer::wm::{UpdateReport, WmTrainer};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let arch = match args.get(1).map(String::as_str).unwrap_or("paper") {
        "tiny" => vxs_runtime::Arch::TINY,
        _ => vxs_runtime::Arch::PAPER,
    };
    let updates: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    for (b, t) in [(16usize, 32usize), (50, 50)] {
        let mut cfg = Config::preset("paper")?;
        cfg.arch = arch;
        cfg.train.batch = b;
        cfg.train.seq_len = t;
        let mut tr = WmTrainer::new(cfg, &Device::Cpu)?;
        let mut room = SyntheticRoom::new(arch, 8.0, 6.0);
        let mut rng = seeded(1);
        let eps = (0..20).map(|_| room.episode(&mut rng)).collect();
        tr.add_episodes(eps)?;
        tr.update()?;
        let t0 = Instant::now();
        for _ in 0..updates {
            if let UpdateReport::Skipped = tr.update()? {
                anyhow::bail!("non-finite update");
            }
        }
        let dt = t0.elapsed().as_secs_f64() / updates as f64;
        println!(
            "batch {b} x len {t}: {:.3} s/update, {:.3} updates/s, {:.0} scans/s (forward+backward+Adam)",
            dt,
            1.0 / dt,
            (b * t) as f64 / dt
        );
    }
    Ok(())
}
