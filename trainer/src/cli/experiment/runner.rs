//! The runner: makes sure each training run and evaluation a suite needs exists (adopting,
//! resuming or starting it through the executor), and reads their numbers back.
//!
//! A run is finished when its `checkpoint/checkpoint.json` counts at least BUDGET env steps
//! and its saved config asked for BUDGET; a checkpoint short of BUDGET is resumed with
//! `--resume --steps BUDGET`; no checkpoint means a fresh start. A run directory whose saved
//! config differs from the requested one (other than the step budget) is refused, and so is
//! an evaluation directory made with another command line.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use super::executor::{Executor, Outcome};
use super::requests::{EvalRequest, TrainRequest};
use super::{err, io, ExperimentArgs};
use crate::checkpoint::Checkpoint;
use crate::cli::CliError;
use crate::config::Config;
use crate::experiment::{
    self as ex, AgentSpec, EpisodeValues, Learner, Perturbation, WeightsUsed, TRAIN_ENV,
};
use crate::sim::BuiltinEnv;

/// How long after the last log line an unfinished run counts as possibly still training.
const BUSY: Duration = Duration::from_secs(120);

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
    /// `finished (skipped)`, `trained`, `resumed from N env steps`, `failed` or
    /// `queued (job N)`.
    pub status: String,
    /// Env steps in the run's checkpoint after this invocation.
    pub env_steps: u64,
    /// The `vxs train` command line of the run.
    pub command: String,
    /// The training error, if it failed.
    pub error: Option<String>,
    /// The scheduler job training it, while it is queued or running.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job: Option<String>,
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

/// Which weights of a finished run are tested.
#[derive(Clone, Copy, PartialEq)]
pub enum Weights {
    /// `RUN/checkpoint`.
    Final,
    /// `RUN/best` where it exists.
    Best,
}

/// A training run's state after [`Runner::ensure_run`].
#[derive(Clone, Debug)]
pub enum RunState {
    /// Trained to the budget.
    Finished(RunRecord),
    /// Its training failed (recorded; the suite goes on without it).
    Failed,
    /// A scheduler job (`rec.job`) is training it.
    Queued(RunRecord),
}

/// The state shared by the suites of one `vxs experiment` call.
pub struct Runner<'a> {
    pub a: &'a ExperimentArgs,
    pub agents: Option<Vec<&'static AgentSpec>>,
    pub explorers: Vec<&'static str>,
    pub weights: Weights,
    pub runs: BTreeMap<(String, u64), RunRecord>,
    pub evals: BTreeMap<String, (EvalRecord, Vec<EpisodeValues>)>,
    pub git: (String, Option<bool>),
    /// Keys of the runs and evaluations the current suite used.
    pub used_runs: Vec<(String, u64)>,
    pub used_evals: Vec<String>,
    pub exec: Box<dyn Executor + 'a>,
    /// The jobs the current suite waits for (its tables are then not written).
    pub suite_waiting: Vec<String>,
    /// Every job some suite waits for.
    pub waiting: Vec<String>,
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
pub fn config_diff(saved: &Config, want: &Config) -> Vec<String> {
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

/// The step budget a config asks for, for agent kind `base`.
pub fn total_steps(c: &Config, base: Learner) -> u64 {
    if base == Learner::Dreamer {
        c.train.total_steps as u64
    } else {
        c.off_policy.total_steps as u64
    }
}

impl Runner<'_> {
    pub fn seeds(&self) -> Vec<u64> {
        (0..self.a.seeds).collect()
    }

    /// The training request of run `spec`/`seed`.
    pub fn train_request(&self, spec: &'static AgentSpec, seed: u64) -> TrainRequest {
        TrainRequest {
            spec,
            env: TRAIN_ENV,
            seed,
            budget: self.a.budget,
            preset: self.a.preset.clone(),
            config: self.a.config.clone(),
            dir: self
                .a
                .out
                .join("runs")
                .join(format!("{}-s{seed}", spec.name)),
        }
    }

    /// Makes sure run `spec`/`seed` is trained to the budget (adopting, resuming, starting
    /// or submitting it).
    pub fn ensure_run(
        &mut self,
        spec: &'static AgentSpec,
        seed: u64,
    ) -> Result<RunState, CliError> {
        let key = (spec.name.to_string(), seed);
        self.used_runs.push(key.clone());
        if let Some(r) = self.runs.get(&key) {
            return Ok(match (&r.error, &r.job) {
                (Some(_), _) => RunState::Failed,
                (None, Some(_)) => RunState::Queued(r.clone()),
                (None, None) => RunState::Finished(r.clone()),
            });
        }
        let t = self.train_request(spec, seed);
        let dir = t.dir.clone();
        let want = crate::cli::train::fresh_config(&t.args(false))?;
        let budget = self.a.budget;
        let ckdir = dir.join("checkpoint");
        let mut rec = RunRecord {
            name: t.name(),
            agent: spec.name.into(),
            seed,
            dir: dir.display().to_string(),
            status: String::new(),
            env_steps: 0,
            command: t.command(),
            error: None,
            job: None,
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
                    t.command(),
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
        if let Some(s) = have.filter(|s| *s >= budget) {
            rec.status = "finished (skipped)".into();
            rec.env_steps = s;
            println!("{}: finished ({s} env steps), not trained again", rec.name);
            self.runs.insert(key, rec.clone());
            return Ok(RunState::Finished(rec));
        }
        let task = t.task();
        if let Some(job) = self.exec.live_job(&task)? {
            rec.status = format!("queued (job {job})");
            rec.env_steps = have.unwrap_or(0);
            rec.job = Some(job);
            self.runs.insert(key, rec.clone());
            return Ok(RunState::Queued(rec));
        }
        let resume = match have {
            Some(s) => {
                let log = dir.join("log.jsonl");
                let recent = std::fs::metadata(&log)
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| SystemTime::now().duration_since(t).ok())
                    .is_some_and(|age| age < BUSY);
                if recent && !self.a.force && !self.exec.ended_job(&task) {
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
        let res = match self.exec.train(&t, resume)? {
            Outcome::Queued(job) => {
                rec.status = format!("queued (job {job})");
                rec.env_steps = have.unwrap_or(0);
                rec.job = Some(job);
                self.runs.insert(key, rec.clone());
                return Ok(RunState::Queued(rec));
            }
            Outcome::Done(res) => res,
        };
        let steps = Checkpoint::read_meta(&ckdir)
            .map(|m| m.counters.env_steps)
            .unwrap_or(0);
        rec.env_steps = steps;
        let failure = match res {
            Err(e) => Some(e),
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
            return Ok(RunState::Failed);
        }
        self.runs.insert(key, rec.clone());
        Ok(RunState::Finished(rec))
    }

    /// The weights of a finished run to test: the policy spec, what it is, the subject.
    pub fn weights_of(&self, spec: &AgentSpec, rec: &RunRecord) -> (String, WeightsUsed, String) {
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

    /// The evaluation request of `policy` on `env` (with `pert`) under `subject`.
    pub fn eval_request(
        &self,
        subject: &str,
        policy: &str,
        env: BuiltinEnv,
        pert: Option<&Perturbation>,
    ) -> EvalRequest {
        EvalRequest {
            subject: subject.into(),
            policy: policy.into(),
            env,
            pert: pert.copied(),
            episodes: self.a.episodes,
            seed: self.a.test_seed,
            max_steps: self.a.max_steps,
            dir: self
                .a
                .out
                .join("eval")
                .join(subject)
                .join(EvalRequest::leaf(env, pert)),
        }
    }

    fn waits_for(&mut self, job: String) {
        self.suite_waiting.push(job.clone());
        self.waiting.push(job);
    }

    /// Evaluates `e` into its directory, or reads that evaluation when it is there and made
    /// by the same command; `None` while a scheduler job (waiting for `after`) makes it.
    pub fn ensure_eval(
        &mut self,
        e: &EvalRequest,
        weights_steps: Option<u64>,
        after: &[String],
    ) -> Result<Option<Vec<EpisodeValues>>, CliError> {
        let dir = e.dir.clone();
        let key = dir.display().to_string();
        self.used_evals.push(key.clone());
        if let Some((_, eps)) = self.evals.get(&key) {
            return Ok(Some(eps.clone()));
        }
        let task = e.task();
        if let Some(job) = self.exec.live_job(&task)? {
            self.waits_for(job);
            return Ok(None);
        }
        let command = e.command();
        let out_str = self.a.out.display().to_string();
        let metrics = dir.join("metrics.json");
        let sidecar = dir.join("eval.json");
        let write_sidecar = || {
            let side = serde_json::json!({
                "command": command, "out": out_str, "weights_env_steps": weights_steps,
            });
            std::fs::write(
                &sidecar,
                serde_json::to_string_pretty(&side).unwrap_or_default(),
            )
            .map_err(io(&sidecar))
        };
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
            } else if self.exec.ended_job(&task) {
                // Made by a scheduler job (after its training finished): record it as
                // this process would have.
                write_sidecar()?;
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
                return Ok(Some(eps));
            }
        }
        match self.exec.eval(e, after)? {
            Outcome::Queued(job) => {
                self.waits_for(job);
                return Ok(None);
            }
            Outcome::Done(res) => res.map_err(err)?,
        }
        write_sidecar()?;
        let text = std::fs::read_to_string(&metrics).map_err(io(&metrics))?;
        let eps = ex::parse_metrics(&text)
            .map_err(|e| err(format!("{}: unreadable metrics: {e}", metrics.display())))?;
        let rec = EvalRecord {
            dir: key.clone(),
            status,
            command,
        };
        self.evals.insert(key, (rec, eps.clone()));
        Ok(Some(eps))
    }

    /// Trains (or adopts, or submits) every seed of `spec`: the finished runs and the
    /// queued ones.
    pub fn runs_of(
        &mut self,
        spec: &'static AgentSpec,
    ) -> Result<(Vec<RunRecord>, Vec<RunRecord>), CliError> {
        let (mut done, mut queued) = (vec![], vec![]);
        for s in self.seeds() {
            match self.ensure_run(spec, s)? {
                RunState::Finished(r) => done.push(r),
                RunState::Queued(r) => {
                    if let Some(j) = &r.job {
                        self.waits_for(j.clone());
                    }
                    queued.push(r)
                }
                RunState::Failed => {}
            }
        }
        Ok((done, queued))
    }
}
