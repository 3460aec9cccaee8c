//! `vxs-export`: the exporter's command line. Parses, dispatches, prints; the work is in the
//! library.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use vxs_export::calibration::RolloutSpec;
use vxs_export::compare::{compare, table, CompareSpec};
use vxs_export::error::io;
use vxs_export::{
    export, inspect, parse_precision, report, CalibrationSource, HeadSet, PrecisionPlan,
};
use vxs_runtime::Precision;
use vxs_trainer::sim::BuiltinEnv;

/// Turn a DREAMer-VXS checkpoint into a model file for vxs-runtime and check it against the
/// float policy.
///
/// Example: vxs-export --checkpoint runs/agent --precision int8 --out policy.vxs
#[derive(Debug, Parser)]
#[command(
    name = "vxs-export",
    version,
    about,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    export: ExportArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print a model file's header, architecture, tensors and precisions; verify its CRC
    /// and everything else the runtime's loader checks.
    Inspect {
        /// The model file.
        file: PathBuf,
    },
    /// Closed loop: the float policy vs exported files (f32, int8, int4) on the same seeds.
    ///
    /// Example: vxs-export compare --checkpoint runs/agent --env complex --episodes 20
    Compare(CompareArgs),
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// Checkpoint directory (holding checkpoint.json, or a `vxs train` run directory).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Weight precision: f32, int8 (per output channel), int4 (groups of 32) or int4g64
    /// (groups of 64 with f16 scales; the paper-size policy then fits 2 MiB of flash).
    #[arg(long, default_value = "int8", value_parser = parse_precision)]
    precision: Precision,
    /// Output model file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Optional heads: policy, policy+prior (surprise) or all (surprise and look-ahead).
    #[arg(long, default_value = "policy")]
    heads: HeadSet,
    /// Calibration sequences for the check against the float policy (0: no check).
    #[arg(long, default_value_t = 8)]
    calibration: usize,
    /// Steps per calibration sequence (the drift figures need 100+).
    #[arg(long, default_value_t = 200)]
    calibration_steps: usize,
    /// Where calibration scans come from: sim (fresh rollouts), replay (the checkpoint's
    /// replay buffer) or mcap:FILE.mcap (the LaserScans of a recorded ROS 2 bag).
    #[arg(long, default_value = "sim")]
    calibration_source: String,
    /// LaserScan topic of --calibration-source mcap:FILE.
    #[arg(long, default_value = "/scan")]
    calibration_topic: String,
    /// World of the calibration rollouts.
    #[arg(long, default_value = "complex")]
    calibration_env: BuiltinEnv,
    /// Behaviour policy of the calibration rollouts (vxs eval --policy syntax; `float` for
    /// the checkpoint's own actor).
    #[arg(long, default_value = "random")]
    drive: String,
    /// Seed of the first calibration episode.
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Keep one weight matrix at another precision, NAME=PRECISION (repeatable).
    #[arg(long)]
    keep: Vec<String>,
    /// Quantise every weight matrix to --precision (drop the default wider layers).
    #[arg(long)]
    no_keep: bool,
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// Checkpoint directory.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Worlds, comma separated.
    #[arg(long, default_value = "complex,maze", value_delimiter = ',')]
    env: Vec<BuiltinEnv>,
    /// Episodes per variant.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Episode length limit.
    #[arg(long, default_value_t = 1000)]
    max_steps: usize,
    /// File precisions, comma separated.
    #[arg(long, default_value = "f32,int8,int4", value_delimiter = ',', value_parser = parse_precision)]
    precisions: Vec<Precision>,
    /// Also write the rows as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The chain names the file and the reason; one line, no backtrace.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Command::Inspect { file }) => {
            let bytes = std::fs::read(&file).map_err(io(&file))?;
            let i = inspect(&bytes).with_context(|| format!("{}", file.display()))?;
            print!("{}", i.text);
            Ok(())
        }
        Some(Command::Compare(a)) => run_compare(&a),
        None => run_export(&cli.export),
    }
}

fn run_export(a: &ExportArgs) -> Result<()> {
    let (Some(dir), Some(out)) = (&a.checkpoint, &a.out) else {
        bail!("--checkpoint DIR and --out FILE are required (or a subcommand: inspect, compare)");
    };
    let mut plan = if a.no_keep {
        PrecisionPlan::uniform(a.precision)
    } else {
        PrecisionPlan::with_defaults(a.precision)
    };
    for k in &a.keep {
        plan.keep(k).map_err(anyhow::Error::msg)?;
    }
    let calibration = match a.calibration_source.as_str() {
        "sim" => CalibrationSource::Sim(RolloutSpec {
            env: a.calibration_env,
            drive: if a.drive == "float" {
                format!("checkpoint:{}", dir.display())
            } else {
                a.drive.clone()
            },
            sequences: a.calibration,
            steps: a.calibration_steps,
            seed: a.seed,
        }),
        "replay" => CalibrationSource::Replay {
            sequences: a.calibration,
            steps: a.calibration_steps,
        },
        s => match s.strip_prefix("mcap:") {
            Some(path) => CalibrationSource::Mcap {
                path: path.into(),
                topic: a.calibration_topic.clone(),
                sequences: a.calibration,
                steps: a.calibration_steps,
            },
            None => bail!("--calibration-source {s}: expected sim, replay or mcap:FILE.mcap"),
        },
    };
    let e = export(dir, &plan, a.heads, &calibration)?;
    std::fs::write(out, &e.bytes).map_err(io(out))?;
    println!("wrote {}", out.display());
    print!("{}", report(&e));
    Ok(())
}

fn run_compare(a: &CompareArgs) -> Result<()> {
    let mut all = Vec::new();
    for env in &a.env {
        let spec = CompareSpec {
            env: *env,
            episodes: a.episodes,
            seed: a.seed,
            max_steps: a.max_steps,
            precisions: a.precisions.clone(),
        };
        let rows = compare(&a.checkpoint, &spec)?;
        let title = format!(
            "{} on {}, {} episodes (seeds {}..{})",
            a.checkpoint.display(),
            env.name(),
            a.episodes,
            a.seed,
            a.seed + a.episodes as u64
        );
        println!("{}", table(&title, &rows));
        all.push(serde_json::json!({ "env": env.name(), "rows": rows }));
    }
    if let Some(p) = &a.json {
        let text = serde_json::to_string_pretty(&all)?;
        std::fs::write(p, text).map_err(io(p))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
