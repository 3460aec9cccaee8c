//! The job records under `DIR/jobs/`: one entry per task, array manifests, submission
//! and the state of what was submitted.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::scheduler::{is_live, parse_sacct, parse_squeue, Live, Scheduler};
use super::script::array_script;
use super::SlurmOptions;
use crate::cli::experiment::{err, io};
use crate::cli::CliError;

/// The last submission of a task (`DIR/jobs/<task>.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Task name.
    pub task: String,
    /// Slurm job id.
    pub job_id: String,
    /// The `vxs` command the job runs.
    pub command: String,
    /// 1 for the first submission of the task, 2 for its resubmission, ...
    pub attempt: u32,
    /// The training budget (training tasks).
    #[serde(default)]
    pub budget: Option<u64>,
    /// The array it is a task of (`array-<n>`: its script and manifest in `DIR/jobs/`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub array: Option<String>,
}

/// One task of an array submission: its index, its own batch script, its command.
#[derive(Clone, Debug)]
pub struct Member {
    /// Task name.
    pub task: String,
    /// `SLURM_ARRAY_TASK_ID` that runs it.
    pub index: u32,
    /// Its batch script (`<task>.sh`, also submittable alone).
    pub script: String,
    /// The `vxs` command it runs.
    pub command: String,
    /// The training budget (training tasks).
    pub budget: Option<u64>,
}

/// `("12", 3)` for array task `12_3`.
pub fn split_task_id(id: &str) -> Option<(&str, u32)> {
    let (a, i) = id.split_once('_')?;
    (!a.is_empty() && a.bytes().all(|b| b.is_ascii_digit()))
        .then_some(())
        .and(i.parse().ok().map(|i| (a, i)))
}

/// The last `n` lines of `path` (empty when it does not exist).
pub fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// The job files of a suite directory and a scheduler to ask about them.
pub struct Jobs {
    /// `DIR/jobs`.
    pub dir: PathBuf,
    sched: Box<dyn Scheduler>,
    queue: Option<BTreeMap<String, Live>>,
}

impl Jobs {
    /// `DIR/jobs`, created.
    pub fn open(out: &Path, sched: Box<dyn Scheduler>) -> Result<Self, CliError> {
        let dir = out.join("jobs");
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        Ok(Self {
            dir,
            sched,
            queue: None,
        })
    }

    /// The scheduler's live jobs (asked once, then kept up to date with what this process
    /// submits and cancels).
    pub fn queue(&mut self) -> Result<&BTreeMap<String, Live>, CliError> {
        if self.queue.is_none() {
            let text = self.sched.queue().map_err(err)?;
            self.queue = Some(parse_squeue(&text));
        }
        Ok(self.queue.as_ref().expect("set above"))
    }

    /// The last submission of `task`.
    pub fn entry(&self, task: &str) -> Option<Entry> {
        let text = std::fs::read_to_string(self.dir.join(format!("{task}.json"))).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// The live job of `task`. A job whose dependency can never be met is cancelled and
    /// counts as gone.
    pub fn live(&mut self, task: &str) -> Result<Option<String>, CliError> {
        let Some(e) = self.entry(task) else {
            return Ok(None);
        };
        let live = self.queue()?.get(&e.job_id).cloned();
        match live {
            Some(l) if is_live(&l) => Ok(Some(e.job_id)),
            Some(l) if l.reason == "DependencyNeverSatisfied" => {
                let _ = self.sched.cancel(&e.job_id);
                if let Some(q) = self.queue.as_mut() {
                    q.remove(&e.job_id);
                }
                Ok(None)
            }
            _ => Ok(None),
        }
    }

    /// Why the last job of `task` ended without its result: the exit status its script
    /// recorded (or sacct's state) and the tail of its output.
    pub fn ended_reason(&mut self, task: &str) -> Option<String> {
        let e = self.entry(task)?;
        let rc = std::fs::read_to_string(self.dir.join(format!("{task}.rc")))
            .ok()
            .map(|s| s.trim().to_string());
        let acct = self
            .sched
            .accounting(std::slice::from_ref(&e.job_id))
            .map(|t| parse_sacct(&t))
            .and_then(|m| m.get(&e.job_id).cloned());
        let mut why = match (rc, acct) {
            (Some(rc), Some((state, _))) => format!("job {} {state}, {rc}", e.job_id),
            (Some(rc), None) => format!("job {} ended, {rc}", e.job_id),
            (None, Some((state, code))) => format!("job {} {state} (exit code {code})", e.job_id),
            (None, None) => format!(
                "job {} ended without an exit status (cancelled, or killed at its time or \
                 memory limit)",
                e.job_id
            ),
        };
        let t = tail(&self.dir.join(format!("{task}.out")), 12);
        if !t.is_empty() {
            why += &format!("; last lines of {}:\n{t}", self.out_path(task).display());
        }
        Some(why)
    }

    /// The output file of `task`'s jobs.
    pub fn out_path(&self, task: &str) -> PathBuf {
        self.dir.join(format!("{task}.out"))
    }

    /// Writes `script` as `<task>.sh`, submits it after `after` and records the job.
    pub fn submit(
        &mut self,
        task: &str,
        script: &str,
        command: &str,
        budget: Option<u64>,
        dependency: Option<&str>,
    ) -> Result<String, CliError> {
        let sh = self.write_task_script(task, script)?;
        let attempt = self.entry(task).map(|e| e.attempt + 1).unwrap_or(1);
        let id = self
            .sched
            .submit(&sh, dependency)
            .map_err(|e| err(format!("{task}: {e}")))?;
        self.record(task, &id, command, attempt, budget, None)?;
        Ok(id)
    }

    /// Writes `<task>.sh` and removes the `<task>.rc` of an earlier attempt.
    fn write_task_script(&self, task: &str, script: &str) -> Result<PathBuf, CliError> {
        let sh = self.dir.join(format!("{task}.sh"));
        std::fs::write(&sh, script).map_err(io(&sh))?;
        let _ = std::fs::remove_file(self.dir.join(format!("{task}.rc")));
        Ok(sh)
    }

    /// Writes `<task>.json` for job `id` and counts the job as pending.
    fn record(
        &mut self,
        task: &str,
        id: &str,
        command: &str,
        attempt: u32,
        budget: Option<u64>,
        array: Option<&str>,
    ) -> Result<(), CliError> {
        let e = Entry {
            task: task.into(),
            job_id: id.into(),
            command: command.into(),
            attempt,
            budget,
            array: array.map(String::from),
        };
        let p = self.dir.join(format!("{task}.json"));
        std::fs::write(&p, serde_json::to_string_pretty(&e).unwrap_or_default()).map_err(io(&p))?;
        let _ = self.queue();
        if let Some(q) = self.queue.as_mut() {
            q.insert(
                id.into(),
                Live {
                    state: "PENDING".into(),
                    reason: String::new(),
                },
            );
        }
        Ok(())
    }

    /// `array-<n>` with `n` one more than any array of the directory.
    fn next_array_name(&self) -> String {
        let n = std::fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().into_string().ok()?;
                name.strip_prefix("array-")?
                    .split('.')
                    .next()?
                    .parse::<u32>()
                    .ok()
            })
            .max()
            .unwrap_or(0);
        format!("array-{}", n + 1)
    }

    /// Submits `members` (trainings when `train`) as one job array (`array-<n>.sh` and its
    /// manifest `array-<n>.tasks`) to start once `dependency` holds; records each task as
    /// job `<array id>_<index>`. Returns the array's name and job id.
    pub fn submit_array(
        &mut self,
        o: &SlurmOptions,
        train: bool,
        members: &[Member],
        dependency: Option<&str>,
    ) -> Result<(String, String), CliError> {
        let name = self.next_array_name();
        let manifest = self.dir.join(format!("{name}.tasks"));
        let mut lines = String::new();
        for m in members {
            self.write_task_script(&m.task, &m.script)?;
            lines += &format!("{} {} {}\n", m.index, m.task, m.command);
        }
        std::fs::write(&manifest, lines).map_err(io(&manifest))?;
        let indices: Vec<u32> = members.iter().map(|m| m.index).collect();
        let sh = self.dir.join(format!("{name}.sh"));
        let script = array_script(o, &name, train, &indices, &self.dir);
        std::fs::write(&sh, script).map_err(io(&sh))?;
        let id = self
            .sched
            .submit(&sh, dependency)
            .map_err(|e| err(format!("{name}: {e}")))?;
        for m in members {
            let attempt = self.entry(&m.task).map(|e| e.attempt + 1).unwrap_or(1);
            let tid = format!("{id}_{}", m.index);
            self.record(&m.task, &tid, &m.command, attempt, m.budget, Some(&name))?;
        }
        Ok((name, id))
    }

    /// Cancels job `id`.
    pub fn cancel(&mut self, id: &str) {
        let _ = self.sched.cancel(id);
        if let Some(q) = self.queue.as_mut() {
            q.remove(id);
        }
    }
}
