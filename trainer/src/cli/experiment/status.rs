//! `vxs experiment --status DIR`: the state of every training run and evaluation of a suite
//! directory, from its files and (when `squeue` answers) the scheduler. Reads only.

use std::collections::BTreeSet;
use std::path::Path;
use std::time::SystemTime;

use super::runner::total_steps;
use super::slurm::{is_live, Entry, Jobs, Live, Sbatch};
use super::{err, CliError};
use crate::experiment as ex;

/// One task's state.
#[derive(Clone, Debug, PartialEq)]
pub enum State {
    /// Has its result.
    Done,
    /// Its job runs (with what it reached, if known).
    Running(String),
    /// Not started: waiting for its job to start (with why) or for a call to submit it.
    Pending(String),
    /// Its last attempt ended without the result (why, with the log's tail).
    Failed(String),
    /// Stopped short of the budget with a checkpoint; the next call resumes it.
    Stopped(String),
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            State::Done => write!(f, "done"),
            State::Running(s) => write!(f, "running ({s})"),
            State::Pending(s) => write!(f, "pending ({s})"),
            State::Failed(s) => write!(f, "failed: {s}"),
            State::Stopped(s) => write!(f, "stopped ({s})"),
        }
    }
}

/// What is known about one task.
#[derive(Clone, Debug, Default)]
pub struct Facts {
    /// Its result is there.
    pub done: bool,
    /// Progress (`env step 340 of 600`, for a run).
    pub progress: Option<String>,
    /// It has something to resume from.
    pub resumable: bool,
    /// Its last job and that job's live state in squeue.
    pub job: Option<(String, Option<Live>)>,
    /// Why its last job ended (exit status, log tail) when it is not live.
    pub ended: Option<String>,
    /// It is being trained in a local process (lock held, or a log line in the last
    /// minutes).
    pub local: bool,
}

/// The state from the facts.
pub fn classify(f: &Facts) -> State {
    let progress = f.progress.clone().unwrap_or_default();
    if f.done {
        return State::Done;
    }
    if let Some((id, Some(l))) = &f.job {
        if is_live(l) {
            let what = if progress.is_empty() {
                format!("job {id}")
            } else {
                format!("job {id}, {progress}")
            };
            return match l.state.as_str() {
                "RUNNING" | "COMPLETING" | "CONFIGURING" => State::Running(what),
                _ if l.reason.is_empty() => State::Pending(format!("{what}, {}", l.state)),
                _ => State::Pending(format!("{what}, {} {}", l.state, l.reason)),
            };
        }
    }
    if f.local {
        return State::Running(format!("local process, {progress}"));
    }
    if let Some(why) = &f.ended {
        return State::Failed(why.clone());
    }
    if f.resumable {
        return State::Stopped(format!("{progress}; the next call resumes it"));
    }
    State::Pending("not submitted".into())
}

/// The last `env_steps` a run's log.jsonl holds.
fn log_env_steps(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("log.jsonl")).ok()?;
    crate::run_log::records(&text)
        .iter()
        .rev()
        .find_map(|v| v["env_steps"].as_u64())
}

/// Env steps in a run's checkpoint (read as JSON: nothing else of the run is opened).
fn checkpoint_steps(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join("checkpoint/checkpoint.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["counters"]["env_steps"].as_u64()
}

fn recently_written(p: &Path, secs: u64) -> bool {
    std::fs::metadata(p)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .is_some_and(|age| age.as_secs() < secs)
}

/// The facts of training run `name` (`<agent>-s<seed>`) in `out`.
pub fn run_facts(out: &Path, name: &str, jobs: Option<&mut Jobs>) -> Facts {
    let run = out.join("runs").join(name);
    let task = format!("train-{name}");
    let entry: Option<Entry> = jobs.as_ref().and_then(|j| j.entry(&task));
    let ck = checkpoint_steps(&run);
    // The budget: the job's, else the one the saved config asked for.
    let budget = entry.as_ref().and_then(|e| e.budget).or_else(|| {
        let agent = name.rsplit_once("-s").map(|x| x.0)?;
        let base = ex::agent(agent)?.base;
        let text = std::fs::read_to_string(run.join("checkpoint/config.toml")).ok()?;
        crate::config::Config::from_toml(&text)
            .ok()
            .map(|c| total_steps(&c, base))
    });
    let now = log_env_steps(&run).max(ck);
    let mut f = Facts {
        done: matches!((ck, budget), (Some(c), Some(b)) if c >= b),
        resumable: ck.is_some(),
        progress: now.map(|s| match budget {
            Some(b) => match ck {
                Some(c) => format!("env step {s} of {b}, checkpoint at {c}"),
                None => format!("env step {s} of {b}, no checkpoint yet"),
            },
            None => format!("env step {s}"),
        }),
        local: out.join("runs").join(format!("{name}.lock")).is_file()
            || (jobs.is_none() && recently_written(&run.join("log.jsonl"), 120)),
        ..Default::default()
    };
    if let (Some(j), Some(e)) = (jobs, entry) {
        let live = j.queue().ok().and_then(|q| q.get(&e.job_id).cloned());
        if !f.done && !live.as_ref().is_some_and(is_live) {
            f.ended = j.ended_reason(&task);
            // A job that stopped at a checkpoint and was not requeued is resumable, not failed.
            if std::fs::read_to_string(j.dir.join(format!("{task}.rc")))
                .is_ok_and(|rc| rc.starts_with("requeued"))
            {
                f.ended = None;
            }
        }
        f.job = Some((e.job_id, live));
    }
    f
}

/// The facts of the evaluation in `out/eval/<subject>/<leaf>`.
pub fn eval_facts(out: &Path, subject: &str, leaf: &str, jobs: Option<&mut Jobs>) -> Facts {
    let dir = out.join("eval").join(subject).join(leaf);
    let task = format!("eval-{subject}-{leaf}");
    let mut f = Facts {
        done: dir.join("metrics.json").is_file(),
        ..Default::default()
    };
    if let Some(j) = jobs {
        if let Some(e) = j.entry(&task) {
            let live = j.queue().ok().and_then(|q| q.get(&e.job_id).cloned());
            if !f.done && !live.as_ref().is_some_and(is_live) {
                f.ended = j.ended_reason(&task);
            }
            f.job = Some((e.job_id, live));
        }
    }
    f
}

fn subdirs(p: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(p)
        .map(|it| {
            it.filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir())
                .filter_map(|e| e.file_name().into_string().ok())
                // `.<leaf>.partial`: an evaluation being written.
                .filter(|n| !n.starts_with('.'))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The status report of `out` (one line per task, failures with their log's tail).
pub fn report(out: &Path, mut jobs: Option<Jobs>) -> String {
    let mut runs: BTreeSet<String> = subdirs(&out.join("runs")).into_iter().collect();
    let mut evals: BTreeSet<(String, String)> = BTreeSet::new();
    for s in subdirs(&out.join("eval")) {
        for l in subdirs(&out.join("eval").join(&s)) {
            evals.insert((s.clone(), l));
        }
    }
    let mut tables_job = None;
    if let Some(j) = &jobs {
        for e in std::fs::read_dir(&j.dir).into_iter().flatten().flatten() {
            let Ok(text) = std::fs::read_to_string(e.path()) else {
                continue;
            };
            let Ok(entry) = serde_json::from_str::<Entry>(&text) else {
                continue;
            };
            if let Some(n) = entry.task.strip_prefix("train-") {
                runs.insert(n.to_string());
            } else if entry.task == "tables" {
                tables_job = Some(entry.job_id);
            } else if let Some(dir) = entry.command.rsplit(" --out ").next() {
                // `vxs eval ... --out DIR/eval/<subject>/<leaf>`.
                let p = Path::new(dir.trim_matches('\''));
                if let (Some(l), Some(s)) = (
                    p.file_name().and_then(|x| x.to_str()),
                    p.parent()
                        .and_then(|x| x.file_name())
                        .and_then(|x| x.to_str()),
                ) {
                    evals.insert((s.to_string(), l.to_string()));
                }
            }
        }
    }
    let mut s = String::new();
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    let mut line = |kind: &str, name: &str, st: State, s: &mut String| {
        let k = match &st {
            State::Done => "done",
            State::Running(_) => "running",
            State::Pending(_) => "pending",
            State::Failed(_) => "failed",
            State::Stopped(_) => "stopped",
        };
        *counts.entry(k).or_default() += 1;
        *s += &format!("{kind:<6}{name:<40} {st}\n");
    };
    for r in &runs {
        let st = classify(&run_facts(out, r, jobs.as_mut()));
        line("train", r, st, &mut s);
    }
    for (subject, leaf) in &evals {
        let st = classify(&eval_facts(out, subject, leaf, jobs.as_mut()));
        line("eval", &format!("{subject}/{leaf}"), st, &mut s);
    }
    for suite in ex::Suite::ALL {
        if out.join(format!("{}.md", suite.name())).is_file() {
            s += &format!("table {:<40} written\n", format!("{}.md", suite.name()));
        }
    }
    if let (Some(id), Some(j)) = (tables_job, jobs.as_mut()) {
        if let Some(l) = j.queue().ok().and_then(|q| q.get(&id).cloned()) {
            s += &format!(
                "table {:<40} job {id} {} {}\n",
                "(all suites)", l.state, l.reason
            );
        }
    }
    let summary: Vec<String> = counts.iter().map(|(k, n)| format!("{n} {k}")).collect();
    s += &format!("\n{}\n", summary.join(", "));
    s
}

/// Prints the report of `dir`.
pub fn run(dir: &Path) -> Result<(), CliError> {
    if !dir.is_dir() {
        return Err(err(format!(
            "--status {}: no such directory",
            dir.display()
        )));
    }
    let jobs = if dir.join("jobs").is_dir() {
        let mut j = Jobs::open(dir, Box::new(Sbatch))?;
        match j.queue() {
            Ok(_) => Some(j),
            Err(e) => {
                eprintln!("status: no scheduler ({e}); from the files only");
                None
            }
        }
    } else {
        None
    };
    print!("{}", report(dir, jobs));
    Ok(())
}
