//! `vxs world-model train` and `vxs world-model eval`.

use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use super::{CliError, EnvArgs};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::config::{Config, ConfigError};
use crate::replay::Replay;
use crate::rng::seeded;
use crate::sim::VecEnv;
use crate::trained::policy_from_spec;
use crate::wm::collect::SimSource;
use crate::wm::plot::{loss_png, scans_png};
use crate::wm::{TrainError, TransitionSource, UpdateReport, WmTrainer, WorldModel};

/// `vxs world-model ...`.
#[derive(Debug, Clone, Args)]
pub struct WorldModelArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: WmCommand,
}

/// World-model subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum WmCommand {
    /// Collect data with a policy and train the world model alone.
    ///
    /// Example: vxs world-model train --env complex --policy random --steps 20000 --preset cpu --seed 0 --out runs/wm
    Train(TrainArgs),
    /// Report recon MSE, 5-step open-loop prediction MSE and reward MAE on held-out sequences.
    ///
    /// Example: vxs world-model eval --checkpoint runs/wm --env complex
    Eval(EvalArgs),
}

/// Arguments of `vxs world-model train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// The world and its perturbations.
    #[command(flatten)]
    pub env: EnvArgs,
    /// Data-collection policy: random, wall or frontier.
    #[arg(long, default_value = "random")]
    pub policy: String,
    /// Total environment steps (default: the preset's `train.total_steps`).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Config preset: paper, cpu, quick or debug.
    #[arg(long, default_value = "cpu")]
    pub preset: String,
    /// A TOML file overlaid on the preset (same keys as the saved config.toml).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run directory: checkpoint, metrics.jsonl, losses.png.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Continue the run saved in --out exactly where it stopped.
    #[arg(long)]
    pub resume: bool,
}

/// Arguments of `vxs world-model eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// Run directory written by `world-model train`.
    #[arg(long, value_name = "DIR")]
    pub checkpoint: PathBuf,
    /// The world the held-out episodes come from (use the training one).
    #[command(flatten)]
    pub env: EnvArgs,
    /// Policy that plays the held-out episodes.
    #[arg(long, default_value = "random")]
    pub policy: String,
    /// Environment steps of held-out data to collect.
    #[arg(long, default_value_t = 3000)]
    pub steps: usize,
    /// Held-out sequences evaluated.
    #[arg(long, default_value_t = 64)]
    pub sequences: usize,
    /// Seed of the held-out episodes (keep it away from the training seed).
    #[arg(long, default_value_t = 1_000_003)]
    pub seed: u64,
}

/// Why a world-model command failed.
#[derive(Debug, thiserror::Error)]
pub enum WmCliError {
    /// Config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Training.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// Checkpoint.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// Tensor maths.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
    /// Anything else, with a message.
    #[error("{0}")]
    Other(String),
}

impl From<WmCliError> for CliError {
    fn from(e: WmCliError) -> Self {
        CliError::WorldModel(Box::new(e))
    }
}

/// Runs a world-model subcommand.
pub fn run(args: &WorldModelArgs) -> Result<(), CliError> {
    match &args.command {
        WmCommand::Train(a) => train(a),
        WmCommand::Eval(a) => eval(a),
    }
}

fn source(
    env: &EnvArgs,
    policy: &str,
    n: usize,
    seed: u64,
    cfg: &Config,
) -> Result<SimSource, CliError> {
    let one = env.build()?;
    let venv = VecEnv::new(one.world().clone(), *one.config(), n)?;
    let policies = (0..n)
        .map(|_| policy_from_spec(policy))
        .collect::<Result<Vec<_>, _>>()?;
    let src = SimSource::new(venv, policies, seed, cfg.arch).map_err(WmCliError::Other)?;
    Ok(src.with_chunk(2 * cfg.train.seq_len.max(50)))
}

fn train(a: &TrainArgs) -> Result<(), CliError> {
    let dev = Device::Cpu;
    let mut t = if a.resume {
        WmTrainer::resume(&a.out, &dev).map_err(WmCliError::from)?
    } else {
        let mut cfg = super::resolve_config(&a.preset, a.config.as_deref())?;
        cfg.seed = a.seed;
        if let Some(s) = a.steps {
            cfg.train.total_steps = s;
        }
        WmTrainer::new(cfg, &dev).map_err(WmCliError::from)?
    };
    if a.resume {
        if let Some(s) = a.steps {
            t.config.train.total_steps = s;
        }
    }
    // Collection restarts from a seed derived from the progress so far, so a resumed run
    // does not replay the same episodes.
    let cseed = t.config.seed ^ t.counters.env_steps.wrapping_mul(0x9e37_79b9);
    let mut src = source(&a.env, &a.policy, t.config.train.envs, cseed, &t.config)?;
    let total = t.config.train.total_steps as u64;
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_position(t.counters.env_steps);
    let res = t.run(&mut src as &mut dyn TransitionSource, &a.out, |c, r| {
        pb.set_position(c.env_steps);
        if let UpdateReport::Applied { terms, .. } = r {
            pb.set_message(format!(
                "upd {} total {:.2} recon {:.4} kl {:.2} rew {:.3} cont {:.3}",
                c.updates,
                terms["loss/total"],
                terms["metric/recon_mse"],
                terms["loss/kl"],
                terms["loss/reward"],
                terms["loss/cont"]
            ));
        }
    });
    pb.finish();
    res.map_err(WmCliError::from)?;
    plot_losses(&a.out)?;
    println!(
        "{} env steps, {} updates ({} skipped non-finite); checkpoint, metrics.jsonl and losses.png in {}",
        t.counters.env_steps,
        t.counters.updates,
        t.counters.nonfinite_skips,
        a.out.display()
    );
    Ok(())
}

/// Draws `DIR/losses.png` from `DIR/metrics.jsonl`.
pub fn plot_losses(dir: &Path) -> Result<(), CliError> {
    let p = dir.join("metrics.jsonl");
    let text = std::fs::read_to_string(&p).map_err(|source| CliError::Io {
        path: p.clone(),
        source,
    })?;
    let keys = [
        "loss/total",
        "loss/recon",
        "loss/kl",
        "loss/reward",
        "loss/cont",
        "metric/recon_mse",
    ];
    let mut series: Vec<(String, Vec<f64>)> =
        keys.iter().map(|k| (k.to_string(), vec![])).collect();
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        for (k, s) in keys.iter().zip(series.iter_mut()) {
            if let Some(x) = v.get(*k).and_then(|x| x.as_f64()) {
                s.1.push(x);
            }
        }
    }
    loss_png(&series, &dir.join("losses.png")).map_err(WmCliError::Other)?;
    Ok(())
}

fn eval(a: &EvalArgs) -> Result<(), CliError> {
    const CONTEXT: usize = 10;
    const HORIZON: usize = 5;
    let dev = Device::Cpu;
    let ck = Checkpoint::load(&a.checkpoint, &dev).map_err(WmCliError::from)?;
    let cfg = ck.config.clone();
    let varmap = candle_nn::VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&varmap, candle_core::DType::F32, &dev);
    let wm = WorldModel::new(&cfg.arch, &cfg.world_model, vb).map_err(WmCliError::from)?;
    ck.apply_weights(&varmap).map_err(WmCliError::from)?;

    let mut src = source(&a.env, &a.policy, 1, a.seed, &cfg)?;
    let mut rng = seeded(a.seed);
    let mut held = Replay::for_arch(&cfg.arch, a.steps + 10_000);
    while held.transitions() < a.steps {
        let (eps, _) = src.collect(100, &mut rng).map_err(WmCliError::Other)?;
        for e in eps {
            held.add(e).map_err(|e| WmCliError::Other(e.to_string()))?;
        }
    }
    let len = CONTEXT + HORIZON;
    let b = held
        .sample(a.sequences * 4, len, cfg.arch.max_range, &mut rng, &dev)
        .map_err(|e| WmCliError::Other(e.to_string()))?;
    // Keep sequences that stay inside one episode, so the open-loop window is meaningful.
    let first: Vec<Vec<f32>> = b.is_first.to_vec2().map_err(WmCliError::from)?;
    let keep: Vec<u32> = (0..first.len() as u32)
        .filter(|&i| first[i as usize][1..].iter().all(|&f| f == 0.0))
        .take(a.sequences)
        .collect();
    if keep.is_empty() {
        return Err(
            WmCliError::Other(format!("held-out episodes are shorter than {len} steps")).into(),
        );
    }
    let idx = Tensor::new(keep.as_slice(), &dev).map_err(WmCliError::from)?;
    let sel = |t: &Tensor| t.index_select(&idx, 0);
    let b = crate::wm::Batch {
        obs: sel(&b.obs).map_err(WmCliError::from)?,
        prev_action: sel(&b.prev_action).map_err(WmCliError::from)?,
        reward: sel(&b.reward).map_err(WmCliError::from)?,
        cont: sel(&b.cont).map_err(WmCliError::from)?,
        is_first: sel(&b.is_first).map_err(WmCliError::from)?,
    };
    let m = |e: candle_core::Error| WmCliError::from(e);
    let out = wm.loss(&b, None).map_err(m)?;
    let pred = wm.open_loop(&b, CONTEXT, HORIZON).map_err(m)?;
    let last_pred = pred
        .narrow(1, HORIZON - 1, 1)
        .map_err(m)?
        .squeeze(1)
        .map_err(m)?;
    let last_real = b
        .obs
        .narrow(1, len - 1, 1)
        .map_err(m)?
        .squeeze(1)
        .map_err(m)?;
    let pred5 = (&last_pred - &last_real)
        .and_then(|d| d.sqr())
        .and_then(|d| d.mean_all())
        .and_then(|d| d.to_scalar::<f32>())
        .map_err(m)? as f64;
    let recon_mse = out.terms["metric/recon_mse"];
    let reward_mae = out.terms["metric/reward_mae"];
    let report = serde_json::json!({
        "recon_mse": recon_mse,
        "pred5_mse": pred5,
        "reward_mae": reward_mae,
        "sequences": keep.len(),
        "context": CONTEXT,
        "horizon": HORIZON,
        "env": a.env.label(),
        "policy": a.policy,
        "seed": a.seed,
        "paper": { "recon_mse": 0.032, "pred5_mse": 0.089, "reward_mae": 1.24 },
    });
    let jp = a.checkpoint.join("world_model_eval.json");
    std::fs::write(
        &jp,
        serde_json::to_string_pretty(&report).unwrap_or_default(),
    )
    .map_err(|source| CliError::Io {
        path: jp.clone(),
        source,
    })?;
    // Picture: sequence 0 at the last step.
    let feat = out.observed.feat().map_err(m)?;
    let f_last = feat
        .narrow(1, len - 1, 1)
        .map_err(m)?
        .squeeze(1)
        .map_err(m)?;
    let recon = wm.decode(&f_last.narrow(0, 0, 1).map_err(m)?).map_err(m)?;
    let v = |t: &Tensor| -> Result<Vec<f32>, WmCliError> { Ok(t.flatten_all()?.to_vec1::<f32>()?) };
    let real0 = v(&last_real.narrow(0, 0, 1).map_err(m)?)?;
    let pred0 = v(&last_pred.narrow(0, 0, 1).map_err(m)?)?;
    let recon0 = v(&recon)?;
    let pp = a.checkpoint.join("world_model_eval.png");
    scans_png(&real0, &recon0, &pred0, &pp).map_err(WmCliError::Other)?;
    println!("recon_mse {recon_mse:.4}  pred5_mse {pred5:.4}  reward_mae {reward_mae:.3}  ({} held-out sequences)", keep.len());
    println!("paper:    0.032            0.089            1.24");
    println!("wrote {} and {}", jp.display(), pp.display());
    Ok(())
}
