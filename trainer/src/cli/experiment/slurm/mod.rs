//! `--executor slurm`: every training run and evaluation becomes a task of a Slurm job
//! array running the same `vxs` binary on the same directories as a local run.
//!
//! Files under `DIR/jobs/`, one set per task (`train-<agent>-s<seed>`,
//! `eval-<subject>-<leaf>`, `tables`): `<task>.sh` (the task's batch script), `<task>.json`
//! (the last submission: job id `<array>_<index>`, command, attempt), `<task>.out` (the
//! task's output, appended over attempts and requeues) and `<task>.rc` (the exit status the
//! script saw). One set per array (`array-<n>`): `array-<n>.sh` (the submitted script, with
//! `#SBATCH --array=...`), `array-<n>.tasks` (the manifest: `INDEX TASK COMMAND` lines; array
//! task INDEX runs `<TASK>.sh`) and `array-<n>.out` (what Slurm itself reports).
//!
//! The runner's requests are collected and submitted at [`Executor::finish`]: the tasks
//! with the same batch header (resources, signal) and the same dependency become one array.
//! The trainings have none, so they form one array (indices 0..N). An evaluation waiting
//! for array task `A_i` gets index `i` in an array submitted with `--dependency=aftercorr:A`
//! (task i starts when training i succeeded); evaluations that wait for nothing share an
//! array too. The last job (`tables`) waits with `afterok` for the arrays (all their tasks)
//! and the earlier jobs still running.
//!
//! A training job resumes its run's checkpoint when there is one. It asks for SIGTERM some
//! time before its limit (`--signal=TERM@S`); the trainer then checkpoints and returns, and
//! the script requeues its array task (`scontrol requeue A_i`), which resumes bit for bit.
//! An evaluation writes into a staging directory and moves its files into place with
//! `metrics.json` last, so an interrupted one leaves nothing that looks finished; on SIGTERM
//! it drops what it has and requeues itself (twice at most).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::err;
use super::executor::{Executor, Outcome};
use super::requests::{EvalRequest, TrainRequest};
use crate::cli::CliError;

mod jobs;
mod scheduler;
mod script;
#[cfg(test)]
mod tests;

pub use jobs::{split_task_id, tail, Entry, Jobs, Member};
pub use scheduler::{array_spec, is_live, parse_sacct, parse_squeue, Live, Sbatch, Scheduler};
pub use script::{array_script, eval_script, tables_script, train_script};

/// The sbatch settings of every job (`vxs experiment --partition ... --mem ...`).
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` of each job (HH:MM:SS, or anything sbatch takes).
    pub time: Option<String>,
    /// `--cpus-per-task` of each job.
    pub cpus: u32,
    /// `--mem` of each job (sbatch syntax: 4G, 4000M).
    pub mem: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// Seconds before the time limit a training job gets SIGTERM to checkpoint.
    pub term_before: u32,
    /// The `vxs` binary the jobs run.
    pub vxs: PathBuf,
    /// Working directory of the jobs (the directory `vxs experiment` was started in, so
    /// relative paths mean the same).
    pub chdir: PathBuf,
}

/// A request waiting for [`Executor::finish`] to submit it.
struct Pending {
    task: String,
    train: bool,
    script: String,
    command: String,
    budget: Option<u64>,
    /// Job ids and placeholders (`@<task>`) of what it waits for.
    after: Vec<String>,
}

/// Tasks to submit as one array: its dependency, and each member with what it waits for.
struct Group {
    dep: Option<String>,
    members: Vec<(Member, Vec<String>)>,
}

/// The placeholder id of `task` until its array is submitted.
fn placeholder(task: &str) -> String {
    format!("@{task}")
}

/// The Slurm executor. Requests are collected and submitted as job arrays at
/// [`Executor::finish`] (they are reported queued under a placeholder id until then).
pub struct Slurm {
    o: SlurmOptions,
    jobs: Jobs,
    experiment_argv: Vec<String>,
    submitted: usize,
    failures: Vec<(String, String)>,
    pending: Vec<Pending>,
    /// Placeholder -> job id of what was submitted.
    resolved: BTreeMap<String, String>,
    /// Array job id -> its indices, for the arrays this process submitted.
    arrays: BTreeMap<String, Vec<u32>>,
}

impl Slurm {
    /// The executor of the suite in `out`; `experiment_argv` is what the `tables` job runs.
    pub fn new(
        o: SlurmOptions,
        out: &Path,
        experiment_argv: Vec<String>,
        sched: Box<dyn Scheduler>,
    ) -> Result<Self, CliError> {
        for p in [&o.chdir, &o.vxs, out] {
            if p.display().to_string().chars().any(char::is_whitespace) {
                return Err(err(format!(
                    "--executor slurm: `{}` has whitespace, which #SBATCH lines cannot hold",
                    p.display()
                )));
            }
        }
        let mut jobs = Jobs::open(out, sched)?;
        jobs.queue()?;
        Ok(Self {
            o,
            jobs,
            experiment_argv,
            submitted: 0,
            failures: vec![],
            pending: vec![],
            resolved: BTreeMap::new(),
            arrays: BTreeMap::new(),
        })
    }

    /// Records why the previous job of `task` ended without its result.
    fn note_failure(&mut self, task: &str) {
        if let Some(why) = self.jobs.ended_reason(task) {
            eprintln!("{task}: previous attempt failed ({why}); resubmitting");
            self.failures.push((task.to_string(), why));
        }
    }

    /// The live job or pending placeholder of `task`.
    fn known(&mut self, task: &str) -> Result<Option<String>, CliError> {
        if self.pending.iter().any(|p| p.task == task) {
            return Ok(Some(placeholder(task)));
        }
        self.jobs.live(task)
    }

    fn enqueue(&mut self, p: Pending) -> Outcome {
        let id = placeholder(&p.task);
        self.pending.push(p);
        Outcome::Queued(id)
    }

    fn resolve(&self, id: &str) -> String {
        self.resolved
            .get(id)
            .cloned()
            .unwrap_or_else(|| id.to_string())
    }

    /// Submits what is pending: the trainings first (the evaluations wait for their ids),
    /// each kind grouped into arrays of one header and one dependency.
    fn flush(&mut self) -> Result<(), CliError> {
        let pending = std::mem::take(&mut self.pending);
        for train in [true, false] {
            // (dependency, members) per array, in the order of the first request of each.
            let mut groups: Vec<Group> = vec![];
            for p in pending.iter().filter(|p| p.train == train) {
                let after: Vec<String> = p.after.iter().map(|a| self.resolve(a)).collect();
                // One dependency on an array task: `aftercorr` in an array of the same
                // indices; otherwise `afterok` on the list (or nothing), indices 0, 1, ...
                let (dep, index) = match after.as_slice() {
                    [] => (None, None),
                    [one] => match split_task_id(one) {
                        Some((a, i)) => (Some(format!("aftercorr:{a}")), Some(i)),
                        None => (Some(format!("afterok:{one}")), None),
                    },
                    many => (Some(format!("afterok:{}", many.join(":"))), None),
                };
                let fits = |g: &Group| {
                    g.dep == dep && index.is_none_or(|i| g.members.iter().all(|m| m.0.index != i))
                };
                let g = match groups.iter().position(fits) {
                    Some(g) => g,
                    None => {
                        groups.push(Group {
                            dep: dep.clone(),
                            members: vec![],
                        });
                        groups.len() - 1
                    }
                };
                let members = &mut groups[g].members;
                let index = index.unwrap_or(members.len() as u32);
                members.push((
                    Member {
                        task: p.task.clone(),
                        index,
                        script: p.script.clone(),
                        command: p.command.clone(),
                        budget: p.budget,
                    },
                    after,
                ));
            }
            for Group { dep, members } in groups {
                let m: Vec<Member> = members.iter().map(|x| x.0.clone()).collect();
                let (name, id) = self.jobs.submit_array(&self.o, train, &m, dep.as_deref())?;
                let indices: Vec<u32> = m.iter().map(|x| x.index).collect();
                let dep_text = dep.as_ref().map(|d| format!(", {d}")).unwrap_or_default();
                println!(
                    "{name}: submitted array job {id} of {} task(s) (--array={}{dep_text}; \
                     manifest {})",
                    m.len(),
                    array_spec(&indices),
                    self.jobs.dir.join(format!("{name}.tasks")).display()
                );
                for (x, after) in &members {
                    let tid = format!("{id}_{}", x.index);
                    let after_text = if after.is_empty() {
                        String::new()
                    } else {
                        format!(" after {}", after.join(","))
                    };
                    println!(
                        "{}: submitted job {tid} ({name}){after_text}: {}",
                        x.task, x.command
                    );
                    self.resolved.insert(placeholder(&x.task), tid);
                }
                self.submitted += m.len();
                self.arrays.insert(id, indices);
            }
        }
        Ok(())
    }

    /// The `afterok` list of the `tables` job: `waiting` with the tasks of an array this
    /// process submitted folded into the array's id when all of them are there.
    fn tables_after(&self, waiting: &[String]) -> Vec<String> {
        let ids: Vec<String> =
            super::suites::dedup(&waiting.iter().map(|w| self.resolve(w)).collect::<Vec<_>>());
        let mut out: Vec<String> = vec![];
        for id in &ids {
            let folded = split_task_id(id).and_then(|(a, _)| {
                let all = self
                    .arrays
                    .get(a)?
                    .iter()
                    .all(|i| ids.contains(&format!("{a}_{i}")));
                all.then(|| a.to_string())
            });
            let x = folded.unwrap_or_else(|| id.clone());
            if !out.contains(&x) {
                out.push(x);
            }
        }
        out
    }
}

impl Executor for Slurm {
    fn train(&mut self, t: &TrainRequest, _resume: bool) -> Result<Outcome, CliError> {
        let task = t.task();
        if let Some(id) = self.known(&task)? {
            return Ok(Outcome::Queued(id));
        }
        self.note_failure(&task);
        let script = train_script(&self.o, t, &self.jobs.dir);
        Ok(self.enqueue(Pending {
            task,
            train: true,
            script,
            command: t.command(),
            budget: Some(t.budget),
            after: vec![],
        }))
    }

    fn eval(&mut self, e: &EvalRequest, after: &[String]) -> Result<Outcome, CliError> {
        let task = e.task();
        if let Some(id) = self.known(&task)? {
            return Ok(Outcome::Queued(id));
        }
        self.note_failure(&task);
        let script = eval_script(&self.o, e, &self.jobs.dir);
        Ok(self.enqueue(Pending {
            task,
            train: false,
            script,
            command: e.command(),
            budget: None,
            after: after.to_vec(),
        }))
    }

    fn live_job(&mut self, task: &str) -> Result<Option<String>, CliError> {
        self.known(task)
    }

    fn ended_job(&mut self, task: &str) -> bool {
        self.jobs.entry(task).is_some() && matches!(self.jobs.live(task), Ok(None))
    }

    fn finish(&mut self, waiting: &[String]) -> Result<(), CliError> {
        self.flush()?;
        let live = self.jobs.live("tables")?;
        if waiting.is_empty() {
            return Ok(());
        }
        if let Some(id) = &live {
            if self.submitted == 0 {
                println!("tables: job {id} writes the tables when the jobs finish");
                return Ok(());
            }
            // It waits for jobs some of which were replaced: a new one waits for these.
            self.jobs.cancel(id);
        }
        let after = self.tables_after(waiting);
        let script = tables_script(&self.o, &self.experiment_argv, &self.jobs.dir);
        let cmd = super::shell(&self.experiment_argv);
        let dep = format!("afterok:{}", after.join(":"));
        let id = self
            .jobs
            .submit("tables", &script, &cmd, None, Some(&dep))?;
        self.submitted += 1;
        println!(
            "tables: submitted job {id} after {}: {cmd}",
            after.join(",")
        );
        Ok(())
    }

    fn failures(&self) -> Vec<(String, String)> {
        self.failures.clone()
    }
}
