//! `vxs experiment`: trains every agent of the requested suites on Complex with one env-step
//! budget and seeds `0..K`, evaluates them (and the classical explorers) on fresh test seeds,
//! and writes the paper's tables as markdown and JSON (docs/results.md). Each training run
//! and evaluation runs in this process (`--executor local`) or as a Slurm job array task
//! (`--executor slurm`, docs/cluster.md).
//!
//! Layout under `--out DIR` (a contract: runs made by hand with `vxs train` in this layout
//! are adopted):
//! - `DIR/runs/<agent>-s<seed>/`: exactly what `vxs train --agent {dreamer|sac|td3} --env
//!   complex --preset P --seed S --steps BUDGET --out DIR/runs/<agent>-s<seed> [ablation
//!   flag] [--config FILE]` writes; the runner runs that command line.
//! - `DIR/eval/<agent>-s<seed>[-best]/<env>[-<perturbation>]/`: `vxs eval --out` of that run
//!   (`metrics.json`, `trajectories.png`) plus `eval.json` (the command and the weights'
//!   env steps); `DIR/eval/<explorer>/<env>[-<perturbation>]/` for the explorers.
//! - `DIR/jobs/`: the Slurm executor's batch scripts, job ids and job output, and its job
//!   arrays (`array-<n>.sh` and the manifest `array-<n>.tasks`).
//! - `DIR/eval/<subject>/.<leaf>.partial/`: an evaluation being written (its files move into
//!   `<leaf>/` when it is done, `metrics.json` last).
//! - `DIR/<suite>.md`, `DIR/<suite>.json`, `DIR/efficiency.png`.
//!
//! Modules: [`requests`] (a training run and an evaluation, typed, with their command
//! lines), [`runner`] (adopt, resume, start), [`suites`] and [`curves`] (the tables),
//! [`executor`] and [`slurm`] (where requests run), [`status`] (`--status DIR`).

use std::path::{Path, PathBuf};

use clap::Args;

use crate::cli::CliError;
use crate::experiment::{self as ex, Suite};
use crate::sim::BuiltinEnv;

pub mod curves;
pub mod executor;
pub mod local;
pub mod requests;
pub mod runner;
pub mod slurm;
pub mod status;
pub mod suites;

use runner::{Runner, Weights};

/// Arguments of `vxs experiment`.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Suites, comma-separated: main, ablation, robustness, efficiency or all.
    #[arg(long, value_delimiter = ',', required_unless_present = "status")]
    pub suite: Vec<String>,
    /// Env steps every agent trains for on Complex.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..), required_unless_present = "status", default_value_t = 1, hide_default_value = true)]
    pub budget: u64,
    /// Training seeds 0..K.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// Output directory (runs/, eval/, jobs/, the tables).
    #[arg(
        long,
        value_name = "DIR",
        required_unless_present = "status",
        default_value = ".",
        hide_default_value = true
    )]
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
    /// Where training runs and evaluations run: `local` (this process, one after the other)
    /// or `slurm` (one Slurm job array task each, evaluations after their training; this
    /// call submits and returns, a last job writes the tables; docs/cluster.md).
    #[arg(long, default_value = "local", value_parser = ["local", "slurm"])]
    pub executor: String,
    /// Slurm partition of the jobs.
    #[arg(long)]
    pub partition: Option<String>,
    /// Slurm time limit of each job (HH:MM:SS or D-HH:MM:SS). A training job that reaches
    /// it checkpoints and is requeued, so it may be shorter than a whole run.
    #[arg(long, value_name = "HH:MM:SS")]
    pub time: Option<String>,
    /// CPUs of each Slurm job (`--cpus-per-task`).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    pub cpus_per_run: u32,
    /// Memory of each Slurm job (sbatch `--mem`: 4G, 8000M).
    #[arg(long)]
    pub mem: Option<String>,
    /// Slurm account of the jobs.
    #[arg(long)]
    pub account: Option<String>,
    /// Seconds before its time limit a training job is sent SIGTERM to checkpoint.
    #[arg(long, default_value_t = 300, value_name = "SECS")]
    pub term_before: u32,
    /// Print the state of every run and evaluation in DIR (from its files and the
    /// scheduler) and exit; changes nothing.
    #[arg(long, value_name = "DIR", conflicts_with = "executor")]
    pub status: Option<PathBuf>,
}

pub(crate) fn err(m: impl Into<String>) -> CliError {
    CliError::Experiment(m.into())
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CliError + '_ {
    move |source| CliError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// `s` as one bash word: as it is when it holds only characters bash reads literally,
/// else single-quoted.
pub(crate) fn quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./:=,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// A shell-readable command line.
pub(crate) fn shell(argv: &[String]) -> String {
    std::iter::once("vxs".to_string())
        .chain(argv.iter().map(|a| quote(a)))
        .collect::<Vec<_>>()
        .join(" ")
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

/// Seconds of a Slurm time limit (`MM`, `MM:SS`, `HH:MM:SS`, `D-HH[:MM[:SS]]`).
pub fn time_limit_secs(t: &str) -> Option<u64> {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (d.parse::<u64>().ok()?, r),
        None => (0, t),
    };
    let f: Vec<u64> = rest
        .split(':')
        .map(|x| x.parse::<u64>().ok())
        .collect::<Option<_>>()?;
    let s = match (t.contains('-'), f.as_slice()) {
        (false, [m]) => m * 60,
        (false, [m, s]) => m * 60 + s,
        (_, [h, m, s]) => h * 3600 + m * 60 + s,
        (true, [h]) => h * 3600,
        (true, [h, m]) => h * 3600 + m * 60,
        _ => return None,
    };
    Some(days * 86_400 + s)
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
        if let Some(t) = &a.time {
            let secs = time_limit_secs(t)
                .ok_or_else(|| err(format!("--time `{t}`: expected HH:MM:SS or D-HH:MM:SS")))?;
            if secs <= a.term_before as u64 {
                return Err(err(format!(
                    "--time {t} leaves no time before the SIGTERM {} s ahead of it (--term-before)",
                    a.term_before
                )));
            }
        }
        Ok(Self {
            a,
            agents,
            explorers,
            weights,
            runs: Default::default(),
            evals: Default::default(),
            git: git_revision(),
            used_runs: vec![],
            used_evals: vec![],
            exec: Box::new(local::Local::new(&a.out)),
            suite_waiting: vec![],
            waiting: vec![],
        })
    }

    /// The trained agents of `suite` that `--agents` selects.
    pub fn suite_agents(&self, suite: Suite) -> Vec<&'static ex::AgentSpec> {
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
}

/// The Slurm options of `a`, for jobs started in the current directory.
fn slurm_options(a: &ExperimentArgs) -> Result<slurm::SlurmOptions, CliError> {
    let vxs = std::env::current_exe().map_err(|e| err(format!("the vxs binary: {e}")))?;
    let chdir = std::env::current_dir().map_err(|e| err(format!("current directory: {e}")))?;
    Ok(slurm::SlurmOptions {
        partition: a.partition.clone(),
        time: a.time.clone(),
        cpus: a.cpus_per_run,
        mem: a.mem.clone(),
        account: a.account.clone(),
        term_before: a.term_before,
        vxs,
        chdir,
    })
}

/// Runs `vxs experiment`.
pub fn run(a: &ExperimentArgs) -> Result<(), CliError> {
    if let Some(dir) = &a.status {
        return status::run(dir);
    }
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
    if a.executor == "slurm" {
        let argv = r.experiment_argv();
        r.exec = Box::new(slurm::Slurm::new(
            slurm_options(a)?,
            &a.out,
            argv,
            Box::new(slurm::Sbatch),
        )?);
    }
    for s in suites {
        match s {
            Suite::Main => r.main_suite()?,
            Suite::Ablation => r.ablation_suite()?,
            Suite::Robustness => r.robustness_suite()?,
            Suite::Efficiency => r.efficiency_suite()?,
        }
    }
    let waiting = suites::dedup(&r.waiting);
    r.exec.finish(&waiting)?;
    let earlier = r.exec.failures();
    if !waiting.is_empty() {
        println!(
            "{} job(s) queued or running; the tables are written by the job `tables` when they \
             succeed (or by this command again). Progress: vxs experiment --status {}",
            waiting.len(),
            a.out.display()
        );
    }
    for (task, why) in &earlier {
        eprintln!("{task}: an earlier job failed and was resubmitted: {why}");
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
mod tests;
