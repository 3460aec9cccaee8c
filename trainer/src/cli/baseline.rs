//! `vxs train --agent {sac,td3}`: resolve the config, build the world, run
//! [`OffPolicyTrainer`] under a progress bar.

use super::CliError;
use crate::baselines::{resolve_config, Algo, OffPolicyTrainer};
use crate::config::{Config, ConfigError};
use crate::sim::{EnvConfig, MapPool};
use crate::wm::TrainError;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// Why a baseline run failed.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// Building the world or reading a file.
    #[error(transparent)]
    Cli(#[from] CliError),
    /// Config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Training.
    #[error(transparent)]
    Train(#[from] TrainError),
}

/// The configuration a fresh `vxs train --agent {sac,td3}` run starts from: preset `preset`,
/// its off-policy overlay, the TOML file `config` (if any), master seed `seed` and
/// `off_policy.algo` set to `algo` (`off_policy.total_steps` is the preset's; `--steps`
/// overrides it afterwards).
pub fn run_config(
    algo: Algo,
    preset: &str,
    config: Option<&Path>,
    seed: u64,
) -> Result<Config, BaselineError> {
    let user = super::read_overlay(config)?;
    let mut cfg = resolve_config(preset, user.as_deref())?;
    cfg.seed = seed;
    cfg.off_policy.algo = Some(algo);
    Ok(cfg)
}

/// Trains `algo` into `out` (`out/checkpoint/`, `out/log.jsonl`, `out/curves.png`,
/// `out/config.toml`): every episode (training and evaluation) draws its map from `pool`;
/// `env` is the episode setting. `steps` overrides `off_policy.total_steps` (also on
/// `resume`); `config` is a TOML overlay file; with `resume` the saved config is used and
/// `preset`, `seed` and `config` are ignored.
#[allow(clippy::too_many_arguments)]
pub fn train(
    algo: Algo,
    pool: MapPool,
    env: EnvConfig,
    preset: &str,
    config: Option<&Path>,
    seed: u64,
    out: &Path,
    steps: Option<usize>,
    resume: bool,
) -> Result<(), BaselineError> {
    let mut t = if resume {
        let t = OffPolicyTrainer::resume(out)?;
        if t.algo != algo {
            return Err(TrainError::Source(format!(
                "{} holds a {} run, not {}",
                out.display(),
                t.algo.name(),
                algo.name()
            ))
            .into());
        }
        t
    } else {
        OffPolicyTrainer::new(run_config(algo, preset, config, seed)?, algo)?
    };
    if let Some(s) = steps {
        t.config.off_policy.total_steps = s;
    }
    let total = t.config.off_policy.total_steps as u64;
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_position(t.counters.env_steps);
    let name = algo.name();
    let res = t.run(pool, env, out, |p| {
        pb.set_position(p.counters.env_steps);
        let g = |k: &str| p.terms.get(k).copied().unwrap_or(f64::NAN);
        let ev = p
            .eval
            .map(|(r, c)| format!(" eval ret {r:.1} cov {c:.3}"))
            .unwrap_or_default();
        pb.set_message(format!(
            "{name} upd {} critic {:.3} actor {:.3} ep ret {:.1}{ev}",
            p.counters.updates,
            g("loss/critic"),
            g("loss/actor"),
            p.train_return.unwrap_or(f64::NAN),
        ));
    });
    pb.finish();
    res?;
    println!(
        "{name}: {} env steps, {} updates ({} skipped non-finite); checkpoint/, log.jsonl and curves.png in {}",
        t.counters.env_steps,
        t.counters.updates,
        t.counters.nonfinite_skips,
        out.display()
    );
    Ok(())
}
