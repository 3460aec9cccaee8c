//! `vxs eval`: a policy on a world for N episodes -> metrics table, metrics.json,
//! trajectories.png.

use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::{CliError, EnvArgs, PoolArgs};
use crate::metrics::{EpisodeMetrics, EpisodeRecorder, Summary};
use crate::policy::{policy_from_spec, Policy, PolicyContext};
use crate::render::{render_png, EpisodeTrace};
use crate::sim::Env;

/// Arguments of `vxs eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// The world and its perturbations.
    #[command(flatten)]
    pub env: EnvArgs,
    /// Evaluate over a pool of maps (each episode on the map its seed picks): prints the
    /// overall table and one row per map, writes metrics.json and per_map.json (no
    /// trajectories.png).
    #[command(flatten)]
    pub pool: PoolArgs,
    /// Policy: random (random walk), wall (wall follower), frontier (frontier exploration),
    /// checkpoint:DIR (a trained actor in candle) or runtime:FILE (an exported model file run
    /// by vxs-runtime, as on the robot).
    #[arg(long, default_value = "frontier")]
    pub policy: String,
    /// Number of episodes (>= 1); episode i uses seed S + i.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// Seed S of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Directory for metrics.json and trajectories.png (nothing is written without it).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Runs one episode of `policy` in `env` from `seed`.
pub fn run_episode(
    env: &mut Env,
    policy: &mut dyn Policy,
    seed: u64,
) -> Result<(EpisodeMetrics, EpisodeTrace), CliError> {
    let mut obs = env.reset(seed)?;
    policy.reset(seed);
    let mut rec = EpisodeRecorder::default();
    rec.start(env);
    let mut trace = EpisodeTrace::default();
    trace.path.push([env.pose().x, env.pose().y]);
    loop {
        let a = policy.act(&obs, &PolicyContext::from_env(env))?;
        let s = env.step(a)?;
        rec.record(&s);
        trace.path.push([s.info.pose.x, s.info.pose.y]);
        obs = s.obs;
        if s.terminated || s.truncated {
            trace.collision = s.info.collision;
            trace.obstacles = env.obstacles().to_vec();
            return Ok((rec.metrics(), trace));
        }
    }
}

/// `vxs eval` over a map pool.
fn run_pool(a: &EvalArgs, spec: &crate::sim::PoolSpec) -> Result<(), CliError> {
    let pool = spec.build()?;
    let mut cfg = a.env.env_config();
    cfg.obstacles.count = a.env.obstacles.unwrap_or(0);
    let mut env = Env::new(pool.world(0).clone(), cfg)?;
    let mut policy = policy_from_spec(&a.policy)?;
    let n = a.episodes as usize;
    let label = format!("{} maps", pool.len());
    let bar = ProgressBar::new(n as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} episodes, eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{} on {label}", policy.name()));
    let mut episodes = Vec::with_capacity(n);
    let mut per_map: std::collections::BTreeMap<String, Vec<EpisodeMetrics>> = Default::default();
    for i in 0..n {
        let seed = a.seed.wrapping_add(i as u64);
        pool.prepare(&mut env, &cfg, seed);
        let (m, _) = run_episode(&mut env, policy.as_mut(), seed)?;
        per_map
            .entry(pool.name_of(seed).to_string())
            .or_default()
            .push(m);
        episodes.push(m);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = Summary::new(episodes);
    println!(
        "{}",
        summary.markdown(&format!("{} on {label}", policy.name()))
    );
    println!("| map | episodes | return | coverage | collision rate |\n|---|---|---|---|---|");
    let per: std::collections::BTreeMap<String, Summary> = per_map
        .into_iter()
        .map(|(k, v)| (k, Summary::new(v)))
        .collect();
    for (name, s) in &per {
        println!(
            "| {name} | {} | {:.1} | {:.3} | {:.2} |",
            s.episodes.len(),
            s.mean.ret,
            s.mean.coverage,
            s.mean.collision
        );
    }
    if let Some(dir) = &a.out {
        let path = write_json(dir, "metrics.json", &summary)?;
        let pm = write_json(dir, "per_map.json", &per)?;
        println!("wrote {} and {}", path.display(), pm.display());
    }
    Ok(())
}

/// Writes `value` as pretty JSON to `dir/name` (creating `dir`); returns the path.
fn write_json(
    dir: &std::path::Path,
    name: &str,
    value: &impl serde::Serialize,
) -> Result<PathBuf, CliError> {
    let io = |path: PathBuf| move |source| CliError::Io { path, source };
    std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
    let path = dir.join(name);
    let json = serde_json::to_string_pretty(value).expect("metrics serialise");
    std::fs::write(&path, json).map_err(io(path.clone()))?;
    Ok(path)
}

/// Runs `vxs eval`.
pub fn run(a: &EvalArgs) -> Result<(), CliError> {
    if let Some(spec) = a.pool.spec() {
        return run_pool(a, &spec);
    }
    let mut env = a.env.build()?;
    let mut policy = policy_from_spec(&a.policy)?;
    let n = a.episodes as usize;
    let bar = ProgressBar::new(n as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} episodes, eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{} on {}", policy.name(), a.env.label()));
    let cells = env.explored().explored().len();
    let mut counts = vec![0u32; cells];
    let mut episodes = Vec::with_capacity(n);
    let mut traces = Vec::with_capacity(n);
    for i in 0..n {
        let (m, t) = run_episode(&mut env, policy.as_mut(), a.seed.wrapping_add(i as u64))?;
        for (c, e) in counts.iter_mut().zip(env.explored().explored()) {
            *c += *e as u32;
        }
        episodes.push(m);
        traces.push(t);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = Summary::new(episodes);
    println!(
        "{}",
        summary.markdown(&format!("{} on {}", policy.name(), a.env.label()))
    );
    if let Some(dir) = &a.out {
        let path = write_json(dir, "metrics.json", &summary)?;
        let png = dir.join("trajectories.png");
        render_png(&png, env.map(), env.explored(), &counts, n, &traces)?;
        println!("wrote {} and {}", path.display(), png.display());
    }
    Ok(())
}
