//! `vxs bench train`: world-model update throughput with our fast ops and with plain candle
//! ops, per batch shape, with a forward / backward / optimiser breakdown.
//!
//! Prints a table and, as its last line,
//! `train-bench: wm_50x50_s=A wm_16x32_s=B behaviour_s=C speedup_vs_plain=D`
//! (seconds per update with the fast ops; D is plain / fast at 50 x 50).

use super::CliError;
use crate::bench::{time_behaviour_phases, time_behaviour_updates, time_wm_updates};
use clap::{Args, Subcommand};

/// Arguments of `vxs bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[command(subcommand)]
    pub command: BenchCommand,
}

/// Benchmarks.
#[derive(Debug, Clone, Subcommand)]
pub enum BenchCommand {
    /// Seconds per world-model update (fast vs plain ops) and per behaviour update.
    ///
    /// Example: vxs bench train --preset paper --reps 3
    Train(TrainBenchArgs),
}

/// Arguments of `vxs bench train`.
#[derive(Debug, Clone, Args)]
pub struct TrainBenchArgs {
    /// Preset whose architecture and loss settings are measured.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Timed updates per measurement (after one warm-up update).
    #[arg(long, default_value_t = 2)]
    pub reps: usize,
    /// Skip the plain-candle runs (no speedup figure then).
    #[arg(long)]
    pub no_plain: bool,
    /// Only the 16 x 32 shape (a quick look; the last line then has no 50 x 50 figures).
    #[arg(long)]
    pub small_only: bool,
    /// Only the behaviour update (from 50 x 50, or 16 x 32 with --small-only): a profile
    /// of imagination alone.
    #[arg(long)]
    pub behaviour_only: bool,
}

/// Runs a bench subcommand.
pub fn run(args: &BenchArgs) -> Result<(), CliError> {
    match &args.command {
        BenchCommand::Train(a) => train(a),
    }
}

fn train(a: &TrainBenchArgs) -> Result<(), CliError> {
    let err = |e: String| CliError::Bench(e);
    let shapes: &[(usize, usize)] = if a.behaviour_only {
        &[]
    } else if a.small_only {
        &[(16, 32)]
    } else {
        &[(16, 32), (50, 50)]
    };
    println!(
        "world-model update, preset {}, {} timed reps after a warm-up ({} threads)",
        a.preset,
        a.reps,
        rayon::current_num_threads()
    );
    println!(
        "{:<8} {:<6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>12}",
        "shape", "ops", "sample_s", "fwd_s", "bwd_s", "adam_s", "total_s", "scans/s", "loss"
    );
    let mut fast_s = std::collections::BTreeMap::new();
    let mut plain_s = std::collections::BTreeMap::new();
    for &(b, t) in shapes {
        let ops: &[&str] = if a.no_plain {
            &["fast"]
        } else {
            &["fast", "plain"]
        };
        for &op in ops {
            let (tm, loss) = time_wm_updates(&a.preset, op, b, t, a.reps).map_err(err)?;
            println!(
                "{:<8} {:<6} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>10.0} {:>12.6}",
                format!("{b}x{t}"),
                op,
                tm.sample_s,
                tm.forward_s,
                tm.backward_s,
                tm.optim_s,
                tm.total(),
                (b * t) as f64 / tm.total(),
                loss
            );
            if op == "fast" {
                fast_s.insert((b, t), tm.total());
            } else {
                plain_s.insert((b, t), tm.total());
            }
        }
    }
    let (bt, bb) = if a.small_only { (16, 32) } else { (50, 50) };
    let (behaviour_s, starts) = time_behaviour_updates(&a.preset, bt, bb, a.reps).map_err(err)?;
    println!(
        "behaviour update: {starts} start states ({bt} x {bb} replayed), horizon from the preset: {behaviour_s:.3} s"
    );
    let (fwd, bwd) = time_behaviour_phases(&a.preset, bt, bb, a.reps).map_err(err)?;
    println!(
        "  of which imagination and losses {fwd:.3} s, backward (actor + critic) {bwd:.3} s, the rest (Adam, EMA) about {:.3} s",
        behaviour_s - fwd - bwd
    );
    let fmt = |v: Option<&f64>| v.map_or("na".to_string(), |x| format!("{x:.3}"));
    let big = if a.small_only { (16, 32) } else { (50, 50) };
    let speedup = match (fast_s.get(&big), plain_s.get(&big)) {
        (Some(f), Some(p)) => format!("{:.2}", p / f),
        _ => "na".into(),
    };
    println!(
        "train-bench: wm_50x50_s={} wm_16x32_s={} behaviour_s={} speedup_vs_plain={}",
        fmt(fast_s.get(&(50, 50))),
        fmt(fast_s.get(&(16, 32))),
        fmt(Some(&behaviour_s)),
        speedup
    );
    Ok(())
}
