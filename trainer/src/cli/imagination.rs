//! `vxs imagination`: predicted vs real return over H-step windows of real episodes
//! (`agent::imagination_quality`), as a table, `imagination.json` and `imagination.png`.

use std::path::PathBuf;

use clap::Args;

use super::world_model::WmCliError;
use super::{CliError, EnvArgs};
use crate::agent::imagination_quality::{self, Agreement};
use crate::figure::save_charts;
use crate::trained::LearnedPolicy;

/// Arguments of `vxs imagination`.
#[derive(Debug, Clone, Args)]
pub struct ImaginationArgs {
    /// A `vxs train` run directory (or its `checkpoint/` / `best/`) holding a DREAMer-VXS agent.
    #[arg(long, value_name = "DIR")]
    pub checkpoint: PathBuf,
    /// The world the real episodes run in.
    #[command(flatten)]
    pub env: EnvArgs,
    /// Real episodes; episode i uses seed S + i.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// Seed S of the first episode (default: the test seeds of the main job).
    #[arg(long, default_value_t = 100_000)]
    pub seed: u64,
    /// Window length H (the imagination horizon).
    #[arg(long, default_value_t = 15)]
    pub horizon: usize,
    /// Steps between window starts.
    #[arg(long, default_value_t = 5)]
    pub stride: usize,
    /// Directory for imagination.json and imagination.png.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

fn row(name: &str, a: &Agreement) -> String {
    format!(
        "| {name} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} | {:.2} | {:+.2} | {:.3} |\n",
        a.n,
        a.real_mean_ci.0,
        a.real_mean_ci.1,
        a.pred_mean_ci.0,
        a.pred_mean_ci.1,
        a.mae,
        a.rmse,
        a.bias,
        a.corr
    )
}

/// Runs `vxs imagination`.
pub fn run(a: &ImaginationArgs) -> Result<(), CliError> {
    let failed = |e: candle_core::Error| -> CliError { WmCliError::Other(e.to_string()).into() };
    let mut policy = LearnedPolicy::load(&a.checkpoint)?;
    let mut env = a.env.build()?;
    let seeds: Vec<u64> = (0..a.episodes).map(|i| a.seed.wrapping_add(i)).collect();
    let report = imagination_quality::evaluate(&mut policy, &mut env, &seeds, a.horizon, a.stride)
        .map_err(failed)?;
    let mut s = format!(
        "{}-step windows every {} steps, {} episodes on {} ({})\n\n\
         | prediction vs real | windows | real mean | predicted mean | MAE | RMSE | bias | corr |\n\
         |---|---|---|---|---|---|---|---|\n",
        a.horizon,
        a.stride,
        a.episodes,
        a.env.label(),
        a.checkpoint.display()
    );
    s += &row("open loop vs extrinsic + bonus", &report.open_loop_vs_total);
    s += &row("policy vs extrinsic + bonus", &report.policy_vs_total);
    s += &row(
        "open loop vs extrinsic only",
        &report.open_loop_vs_extrinsic,
    );
    println!("{s}");
    if let Some(dir) = &a.out {
        let io = |path: PathBuf| move |source| CliError::Io { path, source };
        std::fs::create_dir_all(dir).map_err(io(dir.clone()))?;
        let json = dir.join("imagination.json");
        let text = serde_json::to_string_pretty(&report).expect("report serialises");
        std::fs::write(&json, text).map_err(io(json.clone()))?;
        std::fs::write(dir.join("imagination.md"), &s).map_err(io(dir.join("imagination.md")))?;
        let png = dir.join("imagination.png");
        save_charts(&[imagination_quality::chart(&report)], 1, 720, 560, &png)
            .map_err(|e| CliError::from(WmCliError::Other(e)))?;
        println!(
            "wrote {}, {} and imagination.md",
            json.display(),
            png.display()
        );
    }
    Ok(())
}
