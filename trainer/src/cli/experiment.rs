//! `vxs experiment`: trains every agent of the requested suites on Complex with one env-step
//! budget and seeds `0..K`, evaluates them (and the classical explorers) on fresh test seeds,
//! and writes the paper's tables as markdown and JSON (docs/results.md).
//!
//! Layout under `--out DIR` (a contract: runs made by hand with `vxs train` in this layout
//! are adopted):
//! - `DIR/runs/<agent>-s<seed>/`: exactly what `vxs train --agent {dreamer|sac|td3} --env
//!   complex --preset P --seed S --steps BUDGET --out DIR/runs/<agent>-s<seed> [ablation
//!   flag] [--config FILE]` writes; the runner runs that command line in-process.
//! - `DIR/eval/<agent>-s<seed>[-best]/<env>[-<perturbation>]/`: `vxs eval --out` of that run
//!   (`metrics.json`, `trajectories.png`) plus `eval.json` (the command and the weights'
//!   env steps); `DIR/eval/<explorer>/<env>[-<perturbation>]/` for the explorers.
//! - `DIR/<suite>.md`, `DIR/<suite>.json`, `DIR/efficiency.png`.
//!
//! A run is finished when its `checkpoint/checkpoint.json` counts at least BUDGET env steps
//! and its saved config asked for BUDGET; a checkpoint short of BUDGET is resumed with
//! `--resume --steps BUDGET`; no checkpoint means a fresh start. A run directory whose saved
//! config differs from the requested one (other than the step budget) is refused, and so is
//! an evaluation directory made with another command line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use clap::{Args, Parser};

use super::{CliError, Command};
use crate::checkpoint::Checkpoint;
use crate::config::Config;
use crate::experiment::{
    self as ex, aggregate, AgentSpec, Curve, EpisodeValues, Perturbation, RobustRow, Row, Suite,
    WeightsUsed, PERTURBATIONS,
};
use crate::sim::BuiltinEnv;

/// Arguments of `vxs experiment`.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Suites, comma-separated: main, ablation, robustness, efficiency or all.
    #[arg(long, value_delimiter = ',', required = true)]
    pub suite: Vec<String>,
    /// Env steps every agent trains for on Complex.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub budget: u64,
    /// Training seeds 0..K.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// Output directory (runs/, eval/, the tables).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// DREAMer-VXS preset (SAC and TD3 use the matching off_policy/ overlay, as `vxs train`).
    #[arg(long, default_value = "quick")]
    pub preset: String,
    /// A TOML file overlaid on the preset of every training run (`vxs train --config`).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Test episodes per agent and env (seeds --test-seed, --test-seed + 1, ...).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// Seed of the first test episode (training and its evaluations use hashed seeds and
    /// 1000003.., never these).
    #[arg(long, default_value_t = 100_000)]
    pub test_seed: u64,
    /// Length limit of a test episode (steps of 0.1 s); training uses `vxs train`'s default.
    #[arg(long, default_value_t = 1000)]
    pub max_steps: usize,
    /// Trained agents, comma-separated (default: every agent of the suites): dreamer, sac,
    /// td3, dreamer-deterministic, dreamer-no-curiosity, dreamer-beta1, dreamer-h5,
    /// dreamer-no-recurrent.
    #[arg(long, value_delimiter = ',')]
    pub agents: Option<Vec<String>>,
    /// Test environments of the main suite, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "simple,complex,maze,dynamic"
    )]
    pub envs: Vec<BuiltinEnv>,
    /// Classical explorers, comma-separated (random, wall, frontier), or `none`.
    #[arg(long, value_delimiter = ',', default_value = "random,wall,frontier")]
    pub explorers: Vec<String>,
    /// Which weights of a trained run are tested: `final` (the run's checkpoint/, what
    /// `vxs eval --policy checkpoint:RUN` loads) or `best` (DREAMer-VXS's best periodic
    /// evaluation, RUN/best/, where it exists; SAC and TD3 have none and use final).
    #[arg(long, default_value = "final")]
    pub weights: String,
    /// Efficiency target return (default: the random walk's mean test return on Complex).
    #[arg(long)]
    pub target_return: Option<f64>,
    /// Resume an unfinished run even if its log.jsonl was written in the last 2 minutes (it
    /// may still be training in another process).
    #[arg(long)]
    pub force: bool,
}

fn err(m: impl Into<String>) -> CliError {
    CliError::Experiment(m.into())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CliError + '_ {
    move |source| CliError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// How long after the last log line an unfinished run counts as possibly still training.
const BUSY: Duration = Duration::from_secs(120);

/// A shell-readable command line.
fn shell(argv: &[String]) -> String {
    let q = |s: &String| {
        if !s.is_empty()
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./:=,+".contains(c))
        {
            s.clone()
        } else {
            format!("'{}'", s.replace('\'', "'\\''"))
        }
    };
    std::iter::once("vxs".to_string())
        .chain(argv.iter().map(q))
        .collect::<Vec<_>>()
        .join(" ")
}

fn parse_command(argv: &[String]) -> Result<Command, CliError> {
    super::Cli::try_parse_from(std::iter::once("vxs".to_string()).chain(argv.iter().cloned()))
        .map(|c| c.command)
        .map_err(|e| err(format!("internal command line `{}`: {e}", shell(argv))))
}

/// What one training run of this invocation did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunRecord {
    /// `<agent>-s<seed>`.
    pub name: String,
    /// Agent name.
    pub agent: String,
    /// Training seed.
    pub seed: u64,
    /// The run directory.
    pub dir: String,
    /// `finished (skipped)`, `trained`, `resumed from N env steps` or `failed`.
    pub status: String,
    /// Env steps in the run's checkpoint after this invocation.
    pub env_steps: u64,
    /// The `vxs train` command line of the run.
    pub command: String,
    /// The training error, if it failed.
    pub error: Option<String>,
}

/// What one evaluation of this invocation did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct EvalRecord {
    /// The evaluation directory.
    pub dir: String,
    /// `cached` or `evaluated` (or `re-evaluated (weights changed)`).
    pub status: String,
    /// The `vxs eval` command line.
    pub command: String,
}

#[derive(Clone, Copy, PartialEq)]
enum Weights {
    Final,
    Best,
}

struct Runner<'a> {
    a: &'a ExperimentArgs,
    agents: Option<Vec<&'static AgentSpec>>,
    explorers: Vec<&'static str>,
    weights: Weights,
    runs: BTreeMap<(String, u64), RunRecord>,
    evals: BTreeMap<String, (EvalRecord, Vec<EpisodeValues>)>,
    git: (String, Option<bool>),
    /// Keys of the runs and evaluations the current suite used.
    used_runs: Vec<(String, u64)>,
    used_evals: Vec<String>,
}

fn git_revision() -> (String, Option<bool>) {
    let out = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match out(&["rev-parse", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            let dirty =
                out(&["status", "--porcelain", "--untracked-files=no"]).map(|s| !s.is_empty());
            (rev, dirty)
        }
        _ => ("unknown".into(), None),
    }
}

/// Every `key = value` of a config as flattened TOML paths.
fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&p, x, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

/// The keys where two configs differ, as `key: saved X, requested Y`.
fn config_diff(saved: &Config, want: &Config) -> Vec<String> {
    let table = |c: &Config| {
        let mut m = BTreeMap::new();
        if let Ok(t) = toml::Table::try_from(c) {
            flatten("", &toml::Value::Table(t), &mut m);
        }
        m
    };
    let (s, w) = (table(saved), table(want));
    let keys: std::collections::BTreeSet<&String> = s.keys().chain(w.keys()).collect();
    keys.into_iter()
        .filter(|k| s.get(*k) != w.get(*k))
        .map(|k| {
            let g = |m: &BTreeMap<String, String>| m.get(k).cloned().unwrap_or("-".into());
            format!("{k}: saved {}, requested {}", g(&s), g(&w))
        })
        .collect()
}

/// Holds `DIR/runs/<name>.lock` while a run trains in this process.
struct Lock(PathBuf);

impl Lock {
    fn take(path: PathBuf) -> Result<Self, CliError> {
        if let Ok(text) = std::fs::read_to_string(&path) {
            let pid = text.trim();
            let alive = !pid.is_empty() && Path::new("/proc").join(pid).exists();
            if alive && pid != std::process::id().to_string() {
                return Err(err(format!(
                    "{} is held by process {pid} (another `vxs experiment` training this run); \
                     wait for it or remove the file if that process is gone",
                    path.display()
                )));
            }
        }
        std::fs::write(&path, std::process::id().to_string()).map_err(io(&path))?;
        Ok(Self(path))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn total_steps(c: &Config, base: &str) -> u64 {
    if base == "dreamer" {
        c.train.total_steps as u64
    } else {
        c.off_policy.total_steps as u64
    }
}

impl<'a> Runner<'a> {
    fn new(a: &'a ExperimentArgs) -> Result<Self, CliError> {
        let agents = match &a.agents {
            None => None,
            Some(list) => Some(
                list.iter()
                    .map(|n| {
                        ex::agent(n).ok_or_else(|| {
                            let known: Vec<&str> = ex::AGENTS.iter().map(|a| a.name).collect();
                            err(format!(
                                "unknown --agents entry `{n}` (known: {})",
                                known.join(", ")
                            ))
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?,
            ),
        };
        let explorers = if a.explorers.iter().any(|e| e == "none") {
            vec![]
        } else {
            a.explorers
                .iter()
                .map(|e| {
                    ex::EXPLORERS
                        .iter()
                        .find(|x| x.0 == e)
                        .map(|x| x.0)
                        .ok_or_else(|| {
                            err(format!(
                                "unknown --explorers entry `{e}` (expected random, wall, frontier or none)"
                            ))
                        })
                })
                .collect::<Result<Vec<_>, _>>()?
        };
        let weights = match a.weights.as_str() {
            "final" => Weights::Final,
            "best" => Weights::Best,
            w => return Err(err(format!("--weights `{w}`: expected final or best"))),
        };
        if let Some(t) = a.target_return {
            if !t.is_finite() {
                return Err(err("--target-return must be a finite number"));
            }
        }
        if a.envs.is_empty() {
            return Err(err("--envs is empty"));
        }
        crate::config::Config::preset(&a.preset).map_err(|e| err(format!("--preset: {e}")))?;
        if let Some(c) = &a.config {
            if !c.is_file() {
                return Err(err(format!("--config {}: no such file", c.display())));
            }
        }
        Ok(Self {
            a,
            agents,
            explorers,
            weights,
            runs: BTreeMap::new(),
            evals: BTreeMap::new(),
            git: git_revision(),
            used_runs: vec![],
            used_evals: vec![],
        })
    }

    /// The trained agents of `suite` that `--agents` selects.
    fn suite_agents(&self, suite: Suite) -> Vec<&'static AgentSpec> {
        suite
            .trained_agents()
            .iter()
            .filter_map(|n| ex::agent(n))
            .filter(|s| {
                self.agents
                    .as_ref()
                    .is_none_or(|l| l.iter().any(|x| x.name == s.name))
            })
            .collect()
    }

    fn seeds(&self) -> Vec<u64> {
        (0..self.a.seeds).collect()
    }

    fn run_dir(&self, name: &str, seed: u64) -> PathBuf {
        self.a.out.join("runs").join(format!("{name}-s{seed}"))
    }

    /// The `vxs train` command line of run `spec`, seed `seed` (without `--resume`).
    fn train_argv(&self, spec: &AgentSpec, seed: u64) -> Vec<String> {
        let mut v: Vec<String> = [
            "train",
            "--agent",
            spec.base,
            "--env",
            "complex",
            "--preset",
            &self.a.preset,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend([
            "--seed".into(),
            seed.to_string(),
            "--steps".into(),
            self.a.budget.to_string(),
            "--out".into(),
            self.run_dir(spec.name, seed).display().to_string(),
        ]);
        if let Some(c) = &self.a.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        v.extend(spec.flags.iter().map(|s| s.to_string()));
        v
    }

    /// Makes sure run `spec`/`seed` is trained to the budget (adopting, resuming or starting
    /// it). `None` when its training failed (recorded, the suite goes on).
    fn ensure_run(&mut self, spec: &AgentSpec, seed: u64) -> Result<Option<RunRecord>, CliError> {
        let key = (spec.name.to_string(), seed);
        self.used_runs.push(key.clone());
        if let Some(r) = self.runs.get(&key) {
            return Ok(r.error.is_none().then(|| r.clone()));
        }
        let dir = self.run_dir(spec.name, seed);
        let argv = self.train_argv(spec, seed);
        let Command::Train(targs) = parse_command(&argv)? else {
            return Err(err("internal: not a train command"));
        };
        let want = super::train::fresh_config(&targs)?;
        let budget = self.a.budget;
        let ckdir = dir.join("checkpoint");
        let mut rec = RunRecord {
            name: format!("{}-s{seed}", spec.name),
            agent: spec.name.into(),
            seed,
            dir: dir.display().to_string(),
            status: String::new(),
            env_steps: 0,
            command: shell(&argv),
            error: None,
        };
        let have = if ckdir.join("checkpoint.json").is_file() {
            let meta = Checkpoint::read_meta(&ckdir)
                .map_err(|e| err(format!("{}: {e}", ckdir.display())))?;
            let cpath = ckdir.join("config.toml");
            let text = std::fs::read_to_string(&cpath).map_err(io(&cpath))?;
            let saved =
                Config::from_toml(&text).map_err(|e| err(format!("{}: {e}", cpath.display())))?;
            let mut norm = saved.clone();
            norm.train.total_steps = want.train.total_steps;
            norm.off_policy.total_steps = want.off_policy.total_steps;
            if norm != want {
                let d = config_diff(&norm, &want);
                return Err(err(format!(
                    "{} holds a run with another config than `{}` asks for ({}); refusing to mix \
                     (move it away or choose another --out)",
                    dir.display(),
                    shell(&argv),
                    d.join("; ")
                )));
            }
            let steps = meta.counters.env_steps;
            let asked = total_steps(&saved, spec.base);
            if steps >= budget && asked != budget {
                return Err(err(format!(
                    "{} was trained for a budget of {asked} env steps (now at {steps}), not {budget}; \
                     refusing to mix budgets",
                    dir.display()
                )));
            }
            Some(steps)
        } else {
            None
        };
        let resume = match have {
            Some(s) if s >= budget => {
                rec.status = "finished (skipped)".into();
                rec.env_steps = s;
                println!("{}: finished ({s} env steps), not trained again", rec.name);
                self.runs.insert(key, rec.clone());
                return Ok(Some(rec));
            }
            Some(s) => {
                let log = dir.join("log.jsonl");
                let recent = std::fs::metadata(&log)
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| SystemTime::now().duration_since(t).ok())
                    .is_some_and(|age| age < BUSY);
                if recent && !self.a.force {
                    return Err(err(format!(
                        "{} is unfinished ({s} of {budget} env steps) and its log.jsonl was written \
                         less than {} s ago: it may still be training in another process. Wait, \
                         or pass --force to resume it now",
                        dir.display(),
                        BUSY.as_secs()
                    )));
                }
                rec.status = format!("resumed from {s} env steps");
                true
            }
            None => {
                // A run that died before its first checkpoint: keep its log aside so the
                // fresh run's curve does not mix with it.
                let log = dir.join("log.jsonl");
                if log.is_file() {
                    let stamp = SystemTime::now()
                        .duration_since(SystemTime::UNIX_EPOCH)
                        .map(|d| d.as_secs())
                        .unwrap_or(0);
                    let aside = dir.join(format!("log.jsonl.no-checkpoint-{stamp}"));
                    std::fs::rename(&log, &aside).map_err(io(&log))?;
                }
                rec.status = "trained".into();
                false
            }
        };
        std::fs::create_dir_all(self.a.out.join("runs")).map_err(io(&self.a.out))?;
        let _lock = Lock::take(self.a.out.join("runs").join(format!("{}.lock", rec.name)))?;
        let mut full = argv.clone();
        if resume {
            full.push("--resume".into());
        }
        println!("{}: {}", rec.name, shell(&full));
        let Command::Train(targs) = parse_command(&full)? else {
            return Err(err("internal: not a train command"));
        };
        let res = super::train::run(&targs);
        if crate::interrupt::requested() {
            return Err(err(format!(
                "interrupted while training {} (checkpoint written); run the same command again \
                 to continue",
                rec.name
            )));
        }
        let steps = Checkpoint::read_meta(&ckdir)
            .map(|m| m.counters.env_steps)
            .unwrap_or(0);
        rec.env_steps = steps;
        let failure = match res {
            Err(e) => Some(e.to_string()),
            Ok(()) if steps < budget => {
                Some(format!("training stopped at {steps} of {budget} env steps"))
            }
            Ok(()) => None,
        };
        if let Some(e) = failure {
            eprintln!("{}: training failed: {e}", rec.name);
            rec.status = "failed".into();
            rec.error = Some(e);
            self.runs.insert(key, rec);
            return Ok(None);
        }
        self.runs.insert(key, rec.clone());
        Ok(Some(rec))
    }

    /// The weights of a finished run to test: the policy spec and what it is.
    fn weights_of(&self, spec: &AgentSpec, rec: &RunRecord) -> (String, WeightsUsed, String) {
        let dir = PathBuf::from(&rec.dir);
        let best = dir.join("best");
        if self.weights == Weights::Best && best.join("checkpoint.json").is_file() {
            let steps = std::fs::read_to_string(best.join("best.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v["env_steps"].as_u64())
                .or_else(|| {
                    Checkpoint::read_meta(&best)
                        .ok()
                        .map(|m| m.counters.env_steps)
                })
                .unwrap_or(0);
            let w = WeightsUsed {
                seed: rec.seed,
                kind: "best".into(),
                dir: best.display().to_string(),
                env_steps: steps,
            };
            return (
                format!("checkpoint:{}", best.display()),
                w,
                format!("{}-s{}-best", spec.name, rec.seed),
            );
        }
        let w = WeightsUsed {
            seed: rec.seed,
            kind: "final".into(),
            dir: dir.join("checkpoint").display().to_string(),
            env_steps: rec.env_steps,
        };
        (
            format!("checkpoint:{}", dir.display()),
            w,
            format!("{}-s{}", spec.name, rec.seed),
        )
    }

    /// Evaluates `policy` on `env` (with `pert`) into `DIR/eval/<subject>/<env>[-<pert>]/`,
    /// or reads that evaluation when it is there and made by the same command.
    fn ensure_eval(
        &mut self,
        subject: &str,
        policy: &str,
        env: BuiltinEnv,
        pert: Option<&Perturbation>,
        weights_steps: Option<u64>,
    ) -> Result<Vec<EpisodeValues>, CliError> {
        let leaf = match pert {
            Some(p) => format!("{}-{}", env.name(), p.name),
            None => env.name().to_string(),
        };
        let dir = self.a.out.join("eval").join(subject).join(&leaf);
        let key = dir.display().to_string();
        self.used_evals.push(key.clone());
        if let Some((_, eps)) = self.evals.get(&key) {
            return Ok(eps.clone());
        }
        let mut argv: Vec<String> = vec![
            "eval".into(),
            "--env".into(),
            env.name().into(),
            "--policy".into(),
            policy.into(),
            "--episodes".into(),
            self.a.episodes.to_string(),
            "--seed".into(),
            self.a.test_seed.to_string(),
            "--max-steps".into(),
            self.a.max_steps.to_string(),
        ];
        if let Some(p) = pert {
            for (flag, v) in [
                ("--sensor-noise", p.sensor_noise),
                ("--actuator-noise", p.actuator_noise),
                ("--occlusion", p.occlusion),
            ] {
                if v != 0.0 {
                    argv.extend([flag.to_string(), v.to_string()]);
                }
            }
        }
        argv.extend(["--out".into(), key.clone()]);
        let command = shell(&argv);
        let out_str = self.a.out.display().to_string();
        let metrics = dir.join("metrics.json");
        let sidecar = dir.join("eval.json");
        let mut status = "evaluated".to_string();
        if metrics.is_file() {
            let text = std::fs::read_to_string(&metrics).map_err(io(&metrics))?;
            let eps = ex::parse_metrics(&text)
                .map_err(|e| err(format!("{}: unreadable metrics: {e}", metrics.display())))?;
            let side = std::fs::read_to_string(&sidecar)
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
            let mut fresh = true;
            if let Some(s) = &side {
                let made_by = s["command"].as_str().unwrap_or("");
                // The same command with DIR spelt another way (relative, absolute) is the same.
                let dir_free = |c: &str, out: &str| {
                    if out.is_empty() {
                        c.to_string()
                    } else {
                        c.replace(out, "DIR")
                    }
                };
                let theirs = s["out"].as_str().unwrap_or("");
                if dir_free(made_by, theirs) != dir_free(&command, &out_str) {
                    return Err(err(format!(
                        "{} holds an evaluation made by `{made_by}`, not `{command}`; refusing to \
                         mix (delete it or choose another --out)",
                        dir.display()
                    )));
                }
                if s["weights_env_steps"].as_u64() != weights_steps {
                    fresh = false;
                    status = "re-evaluated (the weights changed)".into();
                }
            }
            if eps.len() as u64 != self.a.episodes {
                return Err(err(format!(
                    "{} holds {} episodes, not the {} requested; refusing to mix (delete it or \
                     choose another --out)",
                    metrics.display(),
                    eps.len(),
                    self.a.episodes
                )));
            }
            if fresh {
                let rec = EvalRecord {
                    dir: key.clone(),
                    status: "cached".into(),
                    command,
                };
                self.evals.insert(key, (rec, eps.clone()));
                return Ok(eps);
            }
        }
        println!("{command}");
        let Command::Eval(eargs) = parse_command(&argv)? else {
            return Err(err("internal: not an eval command"));
        };
        super::eval::run(&eargs)?;
        let side = serde_json::json!({
            "command": command, "out": out_str, "weights_env_steps": weights_steps,
        });
        std::fs::write(
            &sidecar,
            serde_json::to_string_pretty(&side).unwrap_or_default(),
        )
        .map_err(io(&sidecar))?;
        let text = std::fs::read_to_string(&metrics).map_err(io(&metrics))?;
        let eps = ex::parse_metrics(&text)
            .map_err(|e| err(format!("{}: unreadable metrics: {e}", metrics.display())))?;
        let rec = EvalRecord {
            dir: key.clone(),
            status,
            command,
        };
        self.evals.insert(key, (rec, eps.clone()));
        Ok(eps)
    }

    /// Trains (or adopts) every seed of `spec`; the finished runs.
    fn runs_of(&mut self, spec: &AgentSpec) -> Result<Vec<RunRecord>, CliError> {
        let mut out = vec![];
        for s in self.seeds() {
            if let Some(r) = self.ensure_run(spec, s)? {
                out.push(r);
            }
        }
        Ok(out)
    }

    /// The row of trained agent `spec` on `env` (with `pert`); `None` if no seed finished.
    fn trained_row(
        &mut self,
        spec: &AgentSpec,
        env: BuiltinEnv,
        pert: Option<&Perturbation>,
    ) -> Result<Option<Row>, CliError> {
        let runs = self.runs_of(spec)?;
        if runs.is_empty() {
            return Ok(None);
        }
        let mut per_seed = vec![];
        let mut weights = vec![];
        for r in &runs {
            let (policy, w, subject) = self.weights_of(spec, r);
            per_seed.push(self.ensure_eval(&subject, &policy, env, pert, Some(w.env_steps))?);
            weights.push(w);
        }
        let stats = aggregate(&per_seed).map_err(err)?;
        Ok(Some(Row {
            env: env_label(env, pert),
            agent: spec.name.into(),
            label: spec.label.into(),
            seeds: runs.iter().map(|r| r.seed).collect(),
            weights,
            stats,
        }))
    }

    fn explorer_row(
        &mut self,
        name: &str,
        env: BuiltinEnv,
        pert: Option<&Perturbation>,
    ) -> Result<Row, CliError> {
        let eps = self.ensure_eval(name, name, env, pert, None)?;
        Ok(Row {
            env: env_label(env, pert),
            agent: name.into(),
            label: ex::explorer_label(name).unwrap_or(name).into(),
            seeds: vec![],
            weights: vec![],
            stats: aggregate(&[eps]).map_err(err)?,
        })
    }

    fn experiment_command(&self) -> String {
        let a = self.a;
        let mut v: Vec<String> = vec![
            "experiment".into(),
            "--suite".into(),
            a.suite.join(","),
            "--budget".into(),
            a.budget.to_string(),
            "--seeds".into(),
            a.seeds.to_string(),
            "--out".into(),
            a.out.display().to_string(),
            "--preset".into(),
            a.preset.clone(),
            "--episodes".into(),
            a.episodes.to_string(),
            "--test-seed".into(),
            a.test_seed.to_string(),
            "--max-steps".into(),
            a.max_steps.to_string(),
            "--envs".into(),
            a.envs
                .iter()
                .map(|e| e.name())
                .collect::<Vec<_>>()
                .join(","),
            "--explorers".into(),
            if self.explorers.is_empty() {
                "none".into()
            } else {
                self.explorers.join(",")
            },
            "--weights".into(),
            a.weights.clone(),
        ];
        if let Some(l) = &a.agents {
            v.extend(["--agents".into(), l.join(",")]);
        }
        if let Some(c) = &a.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        if let Some(t) = a.target_return {
            v.extend(["--target-return".into(), t.to_string()]);
        }
        if a.force {
            v.push("--force".into());
        }
        shell(&v)
    }

    /// The header every suite's markdown starts with.
    fn preamble(&self, title: &str) -> String {
        let a = self.a;
        format!(
            "# {title}\n\nProduced by `{}` at git revision {}{}. Trained on Complex for {} env steps \
             (preset `{}`{}), seeds {}; tested on {} episodes per env (seeds {}..{}, at most {} steps \
             each) with the {} weights. Cells: mean ± 95% CI (Student t) across the training seeds' \
             means when there are two or more seeds, else across the test episodes (the last \
             column says which); explorers: across episodes. Everything is also in the JSON file \
             next to this one.\n\n",
            self.experiment_command(),
            self.git.0,
            match self.git.1 {
                Some(true) => " (with uncommitted changes)",
                _ => "",
            },
            a.budget,
            a.preset,
            a.config
                .as_ref()
                .map(|c| format!(", overlay `{}`", c.display()))
                .unwrap_or_default(),
            self.seeds()
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            a.episodes,
            a.test_seed,
            a.test_seed + a.episodes - 1,
            a.max_steps,
            a.weights,
        )
    }

    /// Common JSON fields plus the suite's own, written with its markdown.
    fn write(
        &mut self,
        suite: Suite,
        md: &str,
        mut extra: serde_json::Map<String, serde_json::Value>,
    ) -> Result<(), CliError> {
        let a = self.a;
        let runs: Vec<&RunRecord> = dedup(&self.used_runs)
            .iter()
            .filter_map(|k| self.runs.get(k))
            .collect();
        let evals: Vec<&EvalRecord> = dedup(&self.used_evals)
            .iter()
            .filter_map(|k| self.evals.get(k).map(|e| &e.0))
            .collect();
        let mut j = serde_json::json!({
            "suite": suite.name(),
            "command": self.experiment_command(),
            "git_revision": self.git.0,
            "git_dirty": self.git.1,
            "preset": a.preset,
            "config_overlay": a.config.as_ref().map(|c| c.display().to_string()),
            "budget": a.budget,
            "train_env": "complex",
            "seeds": self.seeds(),
            "episodes": a.episodes,
            "test_seeds": [a.test_seed, a.test_seed + a.episodes - 1],
            "max_steps": a.max_steps,
            "weights": a.weights,
            "ci": "95% Student t across the seeds' means with two or more seeds, else across test episodes (see each row's ci_over)",
            "runs": runs,
            "evaluations": evals,
        });
        if let Some(m) = j.as_object_mut() {
            m.append(&mut extra);
        }
        let base = a.out.join(suite.name());
        let mdp = base.with_extension("md");
        std::fs::write(&mdp, md).map_err(io(&mdp))?;
        let jp = base.with_extension("json");
        std::fs::write(&jp, serde_json::to_string_pretty(&j).unwrap_or_default())
            .map_err(io(&jp))?;
        println!("{md}\nwrote {} and {}\n", mdp.display(), jp.display());
        self.used_runs.clear();
        self.used_evals.clear();
        Ok(())
    }

    fn failed_note(&self, specs: &[&AgentSpec]) -> String {
        let mut s = String::new();
        for spec in specs {
            for seed in self.seeds() {
                if let Some(r) = self.runs.get(&(spec.name.to_string(), seed)) {
                    if let Some(e) = &r.error {
                        s += &format!(
                            "\n- {} seed {seed}: training failed ({e}); left out of the table.",
                            spec.label
                        );
                    }
                }
            }
        }
        if s.is_empty() {
            s
        } else {
            format!("\nFailed runs:{s}\n")
        }
    }

    /// Trains (or adopts) every run of `suite`; its agents.
    fn train_suite(&mut self, suite: Suite) -> Result<Vec<&'static AgentSpec>, CliError> {
        let specs = self.suite_agents(suite);
        for s in &specs {
            self.runs_of(s)?;
        }
        Ok(specs)
    }

    /// Writes a suite's markdown (preamble, `intro`, `table`, failed runs) and JSON.
    fn finish(
        &mut self,
        suite: Suite,
        title: &str,
        intro: &str,
        table: &str,
        specs: &[&AgentSpec],
        extra: serde_json::Map<String, serde_json::Value>,
    ) -> Result<(), CliError> {
        let md = format!(
            "{}{intro}{table}{}",
            self.preamble(title),
            self.failed_note(specs)
        );
        self.write(suite, &md, extra)
    }

    fn main_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Main)?;
        let mut rows = vec![];
        for env in self.a.envs.clone() {
            for s in &specs {
                rows.extend(self.trained_row(s, env, None)?);
            }
            for e in self.explorers.clone() {
                rows.push(self.explorer_row(e, env, None)?);
            }
        }
        self.finish(
            Suite::Main,
            "Main comparison (paper Table II layout)",
            "",
            &ex::main_markdown(&rows),
            &specs,
            rows_json(&rows),
        )
    }

    fn ablation_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Ablation)?;
        let mut rows = vec![];
        for s in &specs {
            rows.extend(self.trained_row(s, BuiltinEnv::Complex, None)?);
        }
        self.finish(
            Suite::Ablation,
            "Ablations on Complex (paper Table III layout)",
            "",
            &ex::ablation_markdown(&rows),
            &specs,
            rows_json(&rows),
        )
    }

    fn robustness_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Robustness)?;
        let mut rows = vec![];
        let env = BuiltinEnv::Complex;
        let mut subjects: Vec<(Option<&AgentSpec>, &str)> =
            specs.iter().map(|s| (Some(*s), s.name)).collect();
        subjects.extend(self.explorers.clone().into_iter().map(|e| (None, e)));
        for (spec, name) in subjects {
            let clean: Option<Row> = match spec {
                Some(s) => self.trained_row(s, env, None)?,
                None => Some(self.explorer_row(name, env, None)?),
            };
            let Some(clean) = clean else { continue };
            for p in &PERTURBATIONS {
                let r = match spec {
                    Some(s) => self.trained_row(s, env, Some(p))?,
                    None => Some(self.explorer_row(name, env, Some(p))?),
                };
                if let Some(r) = r {
                    rows.push(RobustRow::new(name, &r.label, p, &clean.stats, r.stats));
                }
            }
        }
        let mut x = rows_json(&rows);
        x.insert(
            "perturbations".into(),
            serde_json::to_value(PERTURBATIONS).unwrap_or_default(),
        );
        self.finish(
            Suite::Robustness,
            "Robustness on Complex",
            "Drop = clean return - perturbed return (means), on the same test seeds; Drop % = \
             Drop / |clean return|. Caveat: the scan at reset is not rewarded (the reward at \
             reset is 0 by definition), so a perturbation that makes it reveal less (occlusion) \
             leaves cells that later steps are rewarded for: its return can rise for every \
             policy. Compare the coverage columns.\n\n",
            &ex::robustness_markdown(&rows),
            &specs,
            x,
        )
    }

    /// Random walk's mean return on the episodes the periodic evaluations of run
    /// `spec`/`seed` use (its training env, one episode per seed, as `vxs eval --policy
    /// random --episodes 1 --seed S` runs it), and those seeds.
    fn random_walk_on_eval_episodes(
        &self,
        spec: &AgentSpec,
        seed: u64,
    ) -> Result<(f64, Vec<u64>), CliError> {
        let Command::Train(targs) = parse_command(&self.train_argv(spec, seed))? else {
            return Err(err("internal: not a train command"));
        };
        let cfg = super::train::fresh_config(&targs)?;
        let seeds = if spec.base == "dreamer" {
            crate::agent::train::eval_episode_seeds(cfg.seed, cfg.agent.eval_episodes)
        } else {
            crate::baselines::train::eval_episode_seeds(cfg.off_policy.eval_episodes)
        };
        let mut env = targs.env.build()?;
        let mut walk = crate::trained::policy_from_spec("random")?;
        let mut sum = 0.0;
        for &s in &seeds {
            sum += super::eval::run_episode(&mut env, walk.as_mut(), s)?.0.ret;
        }
        Ok((sum / seeds.len() as f64, seeds))
    }

    fn efficiency_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Efficiency)?;
        let (target, source) = match self.a.target_return {
            Some(t) => (t, "--target-return".to_string()),
            None => {
                let r = self.explorer_row("random", BuiltinEnv::Complex, None)?;
                (
                    r.stats.ret.mean,
                    format!(
                        "random walk's mean test return on Complex ({} episodes)",
                        r.stats.episodes
                    ),
                )
            }
        };
        let mut curves: Vec<Curve> = vec![];
        let mut rw_seeds = serde_json::Map::new();
        for s in &specs {
            let mut seeds = vec![];
            for r in self.runs_of(s)? {
                let log = PathBuf::from(&r.dir).join("log.jsonl");
                let text = std::fs::read_to_string(&log).map_err(io(&log))?;
                let (rw, eps) = self.random_walk_on_eval_episodes(s, r.seed)?;
                rw_seeds.insert(r.name.clone(), eps.into());
                seeds.push(ex::SeedEvals {
                    seed: r.seed,
                    points: ex::parse_eval_log(&text),
                    random_walk: Some(rw),
                });
            }
            if !seeds.is_empty() {
                curves.push(Curve::new(s.name, s.label, seeds, target));
            }
        }
        let intro = format!(
            "Target return {target:.1} ({source}). Curves: the periodic evaluations each run logs \
             during training (`kind: eval` in its log.jsonl: deterministic policy on Complex, on \
             the run's own evaluation episodes, `agent.eval_every` / `off_policy.eval_every` \
             apart with that many episodes: these differ between DREAMer-VXS and SAC/TD3, and \
             some episodes are far easier than others). So each run's evaluation episodes are \
             also replayed with random walk (`vxs eval --policy random --episodes 1 --seed S` \
             for each seed S in the JSON's `random_walk_seeds`): the second table and the lower \
             panel compare every agent with random walk on the episodes it was evaluated on. \
             \"Env steps to reach\" is the first evaluation at or above the target.\n\n"
        );
        let table = format!(
            "{}\n![return against env steps](efficiency.png)\n",
            ex::efficiency_markdown(&curves, target)
        );
        let png = self.a.out.join("efficiency.png");
        ex::efficiency_png(&curves, target, &format!("target {target:.1}"), &png).map_err(err)?;
        let mut x = serde_json::Map::new();
        x.insert("target_return".into(), target.into());
        x.insert("target_source".into(), source.into());
        x.insert("random_walk_seeds".into(), rw_seeds.into());
        x.insert("figure".into(), png.display().to_string().into());
        x.insert(
            "curves".into(),
            serde_json::to_value(&curves).unwrap_or_default(),
        );
        self.finish(
            Suite::Efficiency,
            "Sample efficiency",
            &intro,
            &table,
            &specs,
            x,
        )
    }
}

fn rows_json(rows: &impl serde::Serialize) -> serde_json::Map<String, serde_json::Value> {
    let mut x = serde_json::Map::new();
    x.insert(
        "rows".into(),
        serde_json::to_value(rows).unwrap_or_default(),
    );
    x
}

fn dedup<T: Clone + PartialEq>(v: &[T]) -> Vec<T> {
    let mut out: Vec<T> = vec![];
    for x in v {
        if !out.contains(x) {
            out.push(x.clone());
        }
    }
    out
}

fn env_label(env: BuiltinEnv, pert: Option<&Perturbation>) -> String {
    let base = match env {
        BuiltinEnv::Complex => "complex (train)".to_string(),
        e => e.name().to_string(),
    };
    match pert {
        Some(p) => format!("{base}, {}", p.label),
        None => base,
    }
}

/// Runs `vxs experiment`.
pub fn run(a: &ExperimentArgs) -> Result<(), CliError> {
    let mut suites = vec![];
    for s in &a.suite {
        for x in Suite::parse_list(s).map_err(err)? {
            if !suites.contains(&x) {
                suites.push(x);
            }
        }
    }
    suites.sort();
    let mut r = Runner::new(a)?;
    for s in &suites {
        if r.suite_agents(*s).is_empty() {
            return Err(err(format!(
                "suite {} has none of the --agents ({}); its agents are {}",
                s.name(),
                a.agents.clone().unwrap_or_default().join(","),
                s.trained_agents().join(", ")
            )));
        }
    }
    std::fs::create_dir_all(&a.out).map_err(io(&a.out))?;
    for s in suites {
        match s {
            Suite::Main => r.main_suite()?,
            Suite::Ablation => r.ablation_suite()?,
            Suite::Robustness => r.robustness_suite()?,
            Suite::Efficiency => r.efficiency_suite()?,
        }
    }
    let failed: Vec<String> = r
        .runs
        .values()
        .filter_map(|x| x.error.as_ref().map(|e| format!("{}: {e}", x.name)))
        .collect();
    if !failed.is_empty() {
        return Err(err(format!(
            "{} training run(s) failed (the tables leave them out): {}",
            failed.len(),
            failed.join("; ")
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_diff_names_the_keys() {
        let a = Config::preset("debug").unwrap();
        let mut b = a.clone();
        b.seed = 3;
        b.agent.horizon = 9;
        let d = config_diff(&a, &b);
        assert_eq!(d.len(), 2, "{d:?}");
        assert!(
            d.iter()
                .any(|x| x.starts_with("agent.horizon: saved 3, requested 9")),
            "{d:?}"
        );
        assert!(config_diff(&a, &a).is_empty());
    }

    #[test]
    fn shell_quotes_what_needs_it() {
        let v = vec!["eval".to_string(), "a b".into(), "x/y.toml".into()];
        assert_eq!(shell(&v), "vxs eval 'a b' x/y.toml");
    }
}
