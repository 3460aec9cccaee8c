//! `vxs train`: the DREAMer-VXS agent, paper Algorithm 1, with a progress bar, `log.jsonl`,
//! `curves.png` and `checkpoint/` in the run directory.

use std::path::PathBuf;

use candle_core::Device;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::world_model::WmCliError;
use super::{CliError, EnvArgs, PoolArgs};
use crate::agent::curves::Curves;
use crate::agent::train::eval_seed;
use crate::agent::AgentTrainer;
use crate::config::Config;
use crate::episode::run_episode;
use crate::experiment::{Ablation, Learner};
use crate::sim::{Env, EnvConfig, MapPool, PoolSpec};
use crate::trained::policy_from_spec;

/// Arguments of `vxs train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// Which agent: dreamer (DREAMer-VXS, the default), sac or td3 (off-policy baselines,
    /// docs/baselines.md; the ablation flags apply to dreamer only).
    #[arg(long, value_enum, default_value_t = Learner::Dreamer)]
    pub agent: Learner,
    /// The world and its perturbations.
    #[command(flatten)]
    pub env: EnvArgs,
    /// A pool of maps to train on instead of one (saved in DIR/pool.json: `--resume`
    /// rebuilds the same pool without the flags). Every run records its maps (names and
    /// cell hashes) in DIR/train_maps.json.
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Config preset: paper, cpu, quick or debug.
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// A TOML file overlaid on the preset (same keys as the saved config.toml); with
    /// --resume, merged over the run's saved configuration instead (see --resume).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run directory: checkpoint/, log.jsonl, curves.png.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Total environment steps (default: the preset's `train.total_steps`).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Continue the run saved in --out exactly where it stopped. With --config, FILE is
    /// merged over the saved configuration: a next stage of the run (learning rates, update
    /// counts, evaluations, budget; not the network, world model or replay settings), which
    /// keeps its own best weights (the earlier ones move to DIR/best-<env steps>).
    #[arg(long)]
    pub resume: bool,
    /// The ablation switches (DREAMer-VXS only).
    #[command(flatten)]
    pub ablation: Ablation,
    /// Replay capacity in transitions (default: the config's `replay.capacity`). With
    /// `--resume` it replaces the checkpoint's: a larger buffer keeps every stored episode, a
    /// smaller one evicts the oldest. DREAMer-VXS only (SAC/TD3: `off_policy` in --config).
    #[arg(long)]
    pub replay_capacity: Option<usize>,
}

fn other(e: impl std::fmt::Display) -> CliError {
    WmCliError::Other(e.to_string()).into()
}

/// With `--resume --config FILE`: the saved configuration with FILE merged over it, if that
/// changes anything (a next stage of the run, `AgentTrainer::resume_with`); `None` when
/// there is no FILE or it only repeats saved values (the experiment runner passes the
/// run's own overlay again).
fn next_stage(a: &TrainArgs, ckdir: &std::path::Path) -> Result<Option<Config>, CliError> {
    let Some(text) = super::read_overlay(a.config.as_deref())? else {
        return Ok(None);
    };
    let path = ckdir.join("config.toml");
    let saved = std::fs::read_to_string(&path).map_err(|source| CliError::Io {
        path: path.clone(),
        source,
    })?;
    let mut saved = Config::from_toml(&saved).map_err(WmCliError::from)?;
    let mut next = saved
        .overlaid("--config", &text)
        .map_err(WmCliError::from)?;
    // --steps sets the budget whatever FILE says.
    if let Some(s) = a.steps {
        saved.train.total_steps = s;
        next.train.total_steps = s;
    }
    Ok((next != saved).then_some(next))
}

/// A next stage keeps its own best evaluation: the weights kept so far (evaluated under the
/// earlier settings) move from `DIR/best` to `DIR/best-<env steps>`.
fn keep_best_aside(out: &std::path::Path, env_steps: u64) -> Result<(), CliError> {
    let best = out.join("best");
    if !best.exists() {
        return Ok(());
    }
    let aside = out.join(format!("best-{env_steps}"));
    std::fs::rename(&best, &aside).map_err(|source| CliError::Io {
        path: aside,
        source,
    })?;
    eprintln!(
        "next stage from {env_steps} env steps: the earlier best weights are in {}",
        out.join(format!("best-{env_steps}")).display()
    );
    Ok(())
}

/// The configuration a fresh run of `a` starts from and saves (every `vxs train` flag
/// applied, `--steps` included), for either agent kind; `--resume` is ignored. The
/// experiment runner compares it with a run directory's saved config before adopting it.
pub fn fresh_config(a: &TrainArgs) -> Result<Config, CliError> {
    match a.agent.algo() {
        None => resolve(a),
        Some(algo) => {
            check_baseline_flags(a)?;
            let mut cfg = super::baseline::run_config(algo, &a.preset, a.config.as_deref(), a.seed)
                .map_err(other)?;
            if let Some(s) = a.steps {
                cfg.off_policy.total_steps = s;
            }
            Ok(cfg)
        }
    }
}

fn check_baseline_flags(a: &TrainArgs) -> Result<(), CliError> {
    if a.ablation.any() {
        return Err(other(
            "the ablation flags apply to --agent dreamer only".to_string(),
        ));
    }
    if a.replay_capacity.is_some() {
        return Err(other(
            "--replay-capacity applies to --agent dreamer only (SAC/TD3: set the off_policy \
             buffer in --config)"
                .to_string(),
        ));
    }
    Ok(())
}

fn resolve(a: &TrainArgs) -> Result<Config, CliError> {
    let mut cfg = super::resolve_config(&a.preset, a.config.as_deref())?;
    cfg.seed = a.seed;
    if let Some(s) = a.steps {
        cfg.train.total_steps = s;
    }
    let ab = &a.ablation;
    if ab.no_curiosity {
        cfg.world_model.curiosity_alpha = 0.0;
    }
    cfg.world_model.deterministic |= ab.deterministic;
    cfg.world_model.no_recurrent |= ab.no_recurrent;
    if let Some(b) = ab.beta {
        cfg.world_model.beta = b;
    }
    if let Some(h) = ab.horizon {
        cfg.agent.horizon = h;
    }
    if let Some(c) = a.replay_capacity {
        cfg.replay.capacity = c;
    }
    cfg.validate().map_err(WmCliError::from)?;
    Ok(cfg)
}

/// Mean return and coverage of random walk and frontier on the run's evaluation seeds (on
/// the run's maps), cached in `DIR/baselines.json`.
fn baselines(
    a: &TrainArgs,
    pool: &MapPool,
    env_cfg: EnvConfig,
    episodes: usize,
    seed: u64,
) -> Result<Vec<(String, f64, f64)>, CliError> {
    let path = a.out.join("baselines.json");
    if let Ok(text) = std::fs::read_to_string(&path) {
        if let Ok(v) = serde_json::from_str::<Vec<(String, f64, f64)>>(&text) {
            return Ok(v);
        }
    }
    let mut out = vec![];
    let mut env = Env::new(pool.world(0).clone(), env_cfg)?;
    for name in ["random", "frontier"] {
        let mut p = policy_from_spec(name)?;
        let (mut r, mut c) = (0.0, 0.0);
        for i in 0..episodes {
            let s = seed.wrapping_add(i as u64);
            pool.prepare(&mut env, &env_cfg, s);
            let (m, _) = run_episode(&mut env, p.as_mut(), s)?;
            r += m.ret / episodes as f64;
            c += m.coverage / episodes as f64;
        }
        out.push((name.to_string(), r, c));
    }
    let _ = std::fs::write(&path, serde_json::to_string(&out).unwrap_or_default());
    Ok(out)
}

fn read_json(path: &std::path::Path) -> Result<Option<serde_json::Value>, CliError> {
    match std::fs::read_to_string(path) {
        Ok(t) => serde_json::from_str(&t)
            .map(Some)
            .map_err(|e| other(format!("{}: {e}", path.display()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(CliError::Io {
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// The maps of the run in `a.out` and the episode settings. A pool's spec is saved in
/// `DIR/pool.json` and read back by `--resume` (pool flags given again must match it);
/// `DIR/train_maps.json` records every map (name, cell hash, size), and a resumed pool run
/// refuses maps whose cells changed.
pub fn run_maps(a: &TrainArgs) -> Result<(MapPool, EnvConfig), CliError> {
    let io = |path: PathBuf| move |source| CliError::Io { path, source };
    std::fs::create_dir_all(&a.out).map_err(io(a.out.clone()))?;
    let spec_path = a.out.join("pool.json");
    let maps_path = a.out.join("train_maps.json");
    let given = a.pool.spec();
    let saved: Option<PoolSpec> = if a.resume {
        read_json(&spec_path)?
            .map(|v| {
                serde_json::from_value(v)
                    .map_err(|e| other(format!("{}: {e}", spec_path.display())))
            })
            .transpose()?
    } else {
        None
    };
    let spec = match (a.resume, saved, given) {
        (true, Some(s), None) => Some(s),
        (true, Some(s), Some(g)) if s == g => Some(s),
        (true, Some(s), Some(g)) => {
            return Err(other(format!(
                "{} trained on the map pool {s:?}, not {g:?}: resume without the pool flags \
                 (the saved pool is rebuilt) or with the same ones",
                a.out.display()
            )))
        }
        (true, None, Some(_)) if a.out.join("checkpoint").exists() => {
            return Err(other(format!(
                "{} trained on a single map; it cannot continue on a map pool",
                a.out.display()
            )))
        }
        (_, _, g) => g,
    };
    let (pool, env_cfg) = match &spec {
        Some(s) => {
            let mut cfg = a.env.env_config();
            cfg.obstacles.count = a.env.obstacles.unwrap_or(0);
            (s.build()?, cfg)
        }
        None => {
            let one = a.env.build()?;
            (MapPool::single(one.world().clone()), *one.config())
        }
    };
    let mut manifest = pool.manifest();
    manifest["pool"] = serde_json::to_value(&spec).unwrap_or_default();
    if a.resume {
        if let Some(old) = read_json(&maps_path)? {
            let key = |v: &serde_json::Value| -> Vec<(String, String)> {
                v["maps"]
                    .as_array()
                    .map(|m| {
                        m.iter()
                            .map(|x| (x["name"].to_string(), x["hash"].to_string()))
                            .collect()
                    })
                    .unwrap_or_default()
            };
            if key(&old) != key(&manifest) {
                let msg = format!(
                    "{} trained on other maps than it resumes on (compare {} with the maps given)",
                    a.out.display(),
                    maps_path.display()
                );
                if spec.is_some() {
                    return Err(other(msg));
                }
                eprintln!("WARNING: {msg}");
            }
        }
    }
    if let Some(s) = &spec {
        let text = serde_json::to_string_pretty(s).expect("spec serialises");
        std::fs::write(&spec_path, text).map_err(io(spec_path.clone()))?;
        eprintln!(
            "map pool: {} maps (--generated {} --map-seed {}, {} map paths), {:.0} % of episodes with {} moving obstacles; list in {}",
            pool.len(),
            s.generated,
            s.map_seed,
            s.maps.len(),
            100.0 * s.dynamic_fraction,
            s.dynamic_obstacles,
            maps_path.display()
        );
    } else if !a.resume && spec_path.exists() {
        // A fresh single-map run must not resume onto an old run's pool.
        std::fs::remove_file(&spec_path).map_err(io(spec_path.clone()))?;
    }
    let text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
    std::fs::write(&maps_path, text).map_err(io(maps_path.clone()))?;
    Ok((pool, env_cfg))
}

/// Runs `vxs train`.
pub fn run(a: &TrainArgs) -> Result<(), CliError> {
    match a.agent.algo() {
        None => {}
        Some(algo) => {
            check_baseline_flags(a)?;
            let (pool, env_cfg) = run_maps(a)?;
            return super::baseline::train(
                algo,
                pool,
                env_cfg,
                &a.preset,
                a.config.as_deref(),
                a.seed,
                &a.out,
                a.steps,
                a.resume,
            )
            .map_err(other);
        }
    }
    let dev = Device::Cpu;
    let ckdir = a.out.join("checkpoint");
    let mut t = if a.resume {
        let next = next_stage(a, &ckdir)?;
        let staged = next.is_some();
        let mut t = AgentTrainer::resume_with(&ckdir, &dev, next).map_err(WmCliError::from)?;
        if staged {
            keep_best_aside(&a.out, t.wm.counters.env_steps)?;
        }
        if let Some(s) = a.steps {
            t.wm.config.train.total_steps = s;
        }
        if let Some(c) = a.replay_capacity {
            t.wm.config.replay.capacity = c;
            t.wm.config.validate().map_err(WmCliError::from)?;
            t.wm.replay.set_capacity(c);
        }
        t
    } else {
        if ckdir.join("checkpoint.json").exists() {
            return Err(other(format!(
                "{} already holds a run; pass --resume to continue it or choose another --out",
                a.out.display()
            )));
        }
        AgentTrainer::new(resolve(a)?, &dev).map_err(WmCliError::from)?
    };
    std::fs::create_dir_all(&a.out).map_err(|source| CliError::Io {
        path: a.out.clone(),
        source,
    })?;
    let cfg_path = a.out.join("config.toml");
    std::fs::write(&cfg_path, t.config().to_toml()).map_err(|source| CliError::Io {
        path: cfg_path.clone(),
        source,
    })?;
    let (pool, env_cfg) = run_maps(a)?;
    let total = t.config().train.total_steps as u64;
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(
            "{bar:25} {pos}/{len} steps {elapsed_precise} eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_position(t.wm.counters.env_steps);
    let start = std::time::Instant::now();
    let steps0 = t.wm.counters.env_steps;
    let res = t.run(&pool, env_cfg, &a.out, |p| {
        pb.set_position(p.counters.env_steps);
        let g = |k: &str| p.terms.get(k).copied().unwrap_or(f64::NAN);
        let eval = p
            .last_eval
            .map(|(_, r, c)| format!(" | eval ret {r:.1} cov {c:.3}"))
            .unwrap_or_default();
        pb.set_message(format!(
            "upd {}/{} | ret {:.1} cov {:.3} | wm {:.2} rew {:.3} kl {:.2} | actor {:.3} critic {:.3} ent {:.2}{eval}",
            p.counters.updates,
            p.behaviour_updates,
            p.recent_return,
            p.recent_coverage,
            g("loss/total"),
            g("loss/reward"),
            g("loss/kl"),
            g("loss/actor"),
            g("loss/critic"),
            g("behaviour/entropy"),
        ));
    });
    pb.finish();
    res.map_err(WmCliError::from)?;
    if crate::interrupt::requested() {
        println!(
            "interrupted at {} env steps; checkpoint written: continue with --resume",
            t.wm.counters.env_steps
        );
        return Ok(());
    }
    let secs = start.elapsed().as_secs_f64();
    let done = t.wm.counters.env_steps - steps0;
    let ag = &t.config().agent;
    let base = baselines(
        a,
        &pool,
        env_cfg,
        ag.eval_episodes.max(5),
        eval_seed(t.config().seed),
    )?;
    let log = a.out.join("log.jsonl");
    let text = std::fs::read_to_string(&log).map_err(|source| CliError::Io {
        path: log.clone(),
        source,
    })?;
    let mut curves = Curves::from_log(&text);
    curves.baselines = base;
    curves.save_png(&a.out.join("curves.png")).map_err(other)?;
    println!(
        "{} env steps ({done} in {secs:.0} s: {:.1} env steps/s), {} world-model and {} behaviour updates ({} skipped non-finite)",
        t.wm.counters.env_steps,
        done as f64 / secs.max(1e-9),
        t.wm.counters.updates,
        t.behaviour.actor_adam.steps(),
        t.wm.counters.nonfinite_skips
    );
    println!(
        "wrote {}/checkpoint/, log.jsonl, curves.png; evaluate with: vxs eval --policy checkpoint:{}",
        a.out.display(),
        a.out.display()
    );
    Ok(())
}
