//! Throughput of the SAC / TD3 baselines (training them: `vxs train --agent {sac,td3}`).
//!
//! ```text
//! cargo run --release -p vxs-trainer --example baselines -- bench --algo sac --preset cpu
//! ```

use clap::{Parser, Subcommand};
use std::time::Instant;
use vxs_trainer::baselines::{resolve_config, Algo, OffPolicyTrainer};
use vxs_trainer::episode::EnvSpec;
use vxs_trainer::policy::learned::command;
use vxs_trainer::rng::seeded;
use vxs_trainer::sim::VecEnv;

#[derive(Parser)]
struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print updates/s and env steps/s (acting with the actor) for a preset.
    Bench {
        #[arg(long)]
        algo: Algo,
        #[arg(long, default_value = "cpu")]
        preset: String,
        /// Override `off_policy.batch`.
        #[arg(long)]
        batch: Option<usize>,
        #[arg(long, default_value_t = 20)]
        updates: usize,
        #[arg(long, default_value_t = 500)]
        steps: usize,
    },
}

// As in the `vxs` binary: mimalloc (glibc's mmap churn) and candle's thread pool off.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> anyhow::Result<()> {
    vxs_trainer::tuning::configure_threads();
    match Args::parse().cmd {
        Cmd::Bench {
            algo,
            preset,
            batch,
            updates,
            steps,
        } => {
            let mut cfg = resolve_config(&preset, None)?;
            if let Some(b) = batch {
                cfg.off_policy.batch = b;
            }
            let n = cfg.off_policy.envs;
            let arch = cfg.arch;
            let t = OffPolicyTrainer::new(cfg.clone(), algo)?;
            let one = EnvSpec::builtin(vxs_trainer::sim::BuiltinEnv::Simple, 1000).build()?;
            let mut venv = VecEnv::new(one.world().clone(), *one.config(), n)?;
            venv.reset(1)?;
            let mut rng = seeded(3);
            // Acting: encoder + actor on N scans, then the simulator step.
            let t0 = Instant::now();
            let mut sim_time = 0.0;
            for _ in 0..steps.div_ceil(n) {
                let x = vxs_trainer::baselines::train::obs_tensor(venv.envs(), &arch)?;
                let a: Vec<Vec<f32>> = t.agent().explore(&x, &mut rng)?.to_vec2()?;
                let cmds: Vec<[f32; 2]> = a.iter().map(|r| command(r, &arch)).collect();
                let s = Instant::now();
                venv.step(&cmds)?;
                sim_time += s.elapsed().as_secs_f64();
            }
            let act = t0.elapsed().as_secs_f64();
            let env_steps = (steps.div_ceil(n) * n) as f64;
            // Fill the replay buffer through a short real run of random actions, then time updates.
            let mut warm = cfg.clone();
            warm.off_policy.warmup = 600;
            warm.off_policy.total_steps = 600;
            warm.off_policy.eval_every = 0;
            warm.off_policy.checkpoint_every = 0;
            warm.replay.save_with_checkpoint = false;
            let dir = std::env::temp_dir().join(format!("vxs-bench-{}", std::process::id()));
            let mut w = OffPolicyTrainer::new(warm, algo)?;
            w.run(one.world().clone(), *one.config(), &dir, |_| {})?;
            let _ = std::fs::remove_dir_all(&dir);
            w.update()?;
            let t1 = Instant::now();
            for _ in 0..updates {
                w.update()?;
            }
            let upd = t1.elapsed().as_secs_f64() / updates as f64;
            let o = &cfg.off_policy;
            let per_step = upd * o.updates_per_train as f64 / o.train_every as f64;
            let act_per = act / env_steps;
            println!(
                "{} preset {preset} batch {}: update {:.1} ms ({:.1}/s); acting {:.2} ms/env step (simulator {:.2}); \
                 at train_every {} x {} updates: {:.1} env steps/s -> 10k steps in {:.0} s",
                algo.name(),
                o.batch,
                upd * 1e3,
                1.0 / upd,
                act_per * 1e3,
                sim_time / env_steps * 1e3,
                o.train_every,
                o.updates_per_train,
                1.0 / (per_step + act_per),
                1e4 * (per_step + act_per)
            );
        }
    }
    Ok(())
}
