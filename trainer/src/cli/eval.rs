//! `vxs eval`: a policy on a world for N episodes -> metrics table, metrics.json,
//! trajectories.png.

use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::{CliError, EnvArgs, HygieneArgs, PoolArgs};
// Also reached as `super::eval::run_episode` from `experiment`.
pub(super) use crate::episode::run_episode;
use crate::metrics::{EpisodeMetrics, Summary};
use crate::policy::Policy;
use crate::render::{render_png, EpisodeTrace};
use crate::sim::Env;
use crate::trained::policy_from_spec;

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
    /// Evaluate on every map of a suite, one table row per map, instead of one map:
    /// `real-maps` (the SLAM maps in sim/maps/real/) or `paper` (simple, complex, maze,
    /// dynamic). With --out: DIR/MAP/metrics.json, DIR/MAP/trajectories.png, DIR/suite.json.
    #[arg(long, value_name = "SUITE", conflicts_with_all = ["map", "env", "generated", "maps"])]
    pub suite: Option<Suite>,
    /// Clean-up of --map / suite maps.
    #[command(flatten)]
    pub hygiene: HygieneArgs,
}

/// The evaluation suites of `vxs eval --suite`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Suite {
    /// The maps made by SLAM on real robots, shipped in sim/maps/real/.
    RealMaps,
    /// The four built-in maps of the paper.
    Paper,
}

/// Where the real-maps suite lives (the sim crate's `maps/real/`).
pub const REAL_MAPS_DIR: &str = crate::sim::builtin::REAL_MAPS_DIR;

/// The map files (`*.yaml`, sorted) of the real-maps suite.
pub fn real_map_files() -> Result<Vec<PathBuf>, CliError> {
    let dir = std::path::Path::new(REAL_MAPS_DIR);
    let io = |source| CliError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut out = vec![];
    for e in std::fs::read_dir(dir).map_err(io)? {
        let f = e.map_err(io)?.path();
        if f.extension().is_some_and(|x| x == "yaml") {
            out.push(f);
        }
    }
    out.sort();
    Ok(out)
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

/// One map's episodes: metrics, explored counts per cell, traces.
fn run_map(
    env: &mut Env,
    policy: &mut dyn Policy,
    a: &EvalArgs,
    label: &str,
) -> Result<(Summary, Vec<u32>, Vec<EpisodeTrace>), CliError> {
    let n = a.episodes as usize;
    let bar = ProgressBar::new(n as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} episodes, eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(format!("{} on {label}", policy.name()));
    let cells = env.explored().explored().len();
    let mut counts = vec![0u32; cells];
    let mut episodes = Vec::with_capacity(n);
    let mut traces = Vec::with_capacity(n);
    for i in 0..n {
        let (m, t) = run_episode(env, policy, a.seed.wrapping_add(i as u64))?;
        for (c, e) in counts.iter_mut().zip(env.explored().explored()) {
            *c += *e as u32;
        }
        episodes.push(m);
        traces.push(t);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((Summary::new(episodes), counts, traces))
}

/// "policy had nothing left to do in N of M episodes (from step S on average)", if any.
fn finished_note(name: &str, traces: &[EpisodeTrace]) -> Option<String> {
    let steps: Vec<usize> = traces.iter().filter_map(|t| t.finished_at).collect();
    if steps.is_empty() {
        return None;
    }
    let mean = steps.iter().sum::<usize>() as f64 / steps.len() as f64;
    Some(format!(
        "{name}: no reachable frontier left in {} of {} episodes (from step {mean:.0} on average)",
        steps.len(),
        traces.len()
    ))
}

/// `vxs eval --suite`: every map of the suite, one row each.
fn run_suite(a: &EvalArgs, suite: Suite) -> Result<(), CliError> {
    let hygiene = a.hygiene.hygiene();
    let maps: Vec<(String, EnvArgs)> = match suite {
        Suite::RealMaps => real_map_files()?
            .into_iter()
            .map(|f| {
                let name = f
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let mut e = a.env.clone();
                e.map = Some(f);
                (name, e)
            })
            .collect(),
        Suite::Paper => crate::sim::BuiltinEnv::ALL
            .into_iter()
            .map(|b| {
                let mut e = a.env.clone();
                e.env = b;
                e.map = None;
                (b.name().to_string(), e)
            })
            .collect(),
    };
    if maps.is_empty() {
        return Err(CliError::Io {
            path: REAL_MAPS_DIR.into(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no *.yaml map files"),
        });
    }
    let mut policy = policy_from_spec(&a.policy)?;
    let suite_name = clap::ValueEnum::to_possible_value(&suite)
        .map(|v| v.get_name().to_string())
        .unwrap_or_default();
    println!(
        "{} on suite {suite_name}, {} episodes per map\n",
        policy.name(),
        a.episodes
    );
    println!(
        "| map | size (m) | cells | resolution (m) | coverage | path length (m) | collision rate | return | s / episode |\n|---|---|---|---|---|---|---|---|---|"
    );
    let mut rows = serde_json::Map::new();
    let mut notes = vec![];
    for (name, e) in &maps {
        let mut env = e.build_with(&hygiene)?;
        let t0 = std::time::Instant::now();
        let (summary, counts, traces) = run_map(&mut env, policy.as_mut(), a, name)?;
        let secs = t0.elapsed().as_secs_f64() / a.episodes as f64;
        let m = env.map();
        let res = m.resolution();
        println!(
            "| {name} | {:.1} x {:.1} | {} x {} | {res} | {:.3} | {:.1} | {:.2} | {:.1} | {secs:.2} |",
            m.width() as f64 * res,
            m.height() as f64 * res,
            m.width(),
            m.height(),
            summary.mean.coverage,
            summary.mean.path_length_m,
            summary.mean.collision,
            summary.mean.ret,
        );
        if let Some(note) = finished_note(&format!("{} on {name}", policy.name()), &traces) {
            notes.push(note);
        }
        if let Some(dir) = &a.out {
            let sub = dir.join(name);
            write_json(&sub, "metrics.json", &summary)?;
            render_png(
                &sub.join("trajectories.png"),
                env.map(),
                env.explored(),
                &counts,
                traces.len(),
                &traces,
            )?;
        }
        rows.insert(
            name.clone(),
            serde_json::json!({
                "width_cells": m.width(),
                "height_cells": m.height(),
                "resolution": res,
                "mean": summary.mean,
                "ci95": summary.ci95,
                "seconds_per_episode": secs,
                "finished_at": traces.iter().map(|t| t.finished_at).collect::<Vec<_>>(),
            }),
        );
    }
    for n in &notes {
        println!("{n}");
    }
    if let Some(dir) = &a.out {
        let path = write_json(dir, "suite.json", &rows)?;
        println!("\nwrote {}", path.display());
    }
    Ok(())
}

/// Runs `vxs eval`.
pub fn run(a: &EvalArgs) -> Result<(), CliError> {
    if let Some(suite) = a.suite {
        return run_suite(a, suite);
    }
    if let Some(spec) = a.pool.spec() {
        return run_pool(a, &spec);
    }
    let mut env = a.env.build_with(&a.hygiene.hygiene())?;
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
    if let Some(note) = finished_note(&policy.name(), &traces) {
        println!("{note}");
    }
    if let Some(dir) = &a.out {
        let path = write_json(dir, "metrics.json", &summary)?;
        let png = dir.join("trajectories.png");
        render_png(&png, env.map(), env.explored(), &counts, n, &traces)?;
        println!("wrote {} and {}", path.display(), png.display());
    }
    Ok(())
}
