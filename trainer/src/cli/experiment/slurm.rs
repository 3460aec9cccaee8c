//! `--executor slurm`: every training run and evaluation becomes a Slurm job running the
//! same `vxs` binary on the same directories as a local run.
//!
//! Files under `DIR/jobs/`, one set per task (`train-<agent>-s<seed>`,
//! `eval-<subject>-<leaf>`, `tables`): `<task>.sh` (the batch script), `<task>.json` (the
//! last submission: job id, command, attempt), `<task>.out` (the job's output, appended
//! over attempts and requeues) and `<task>.rc` (the exit status the script saw).
//!
//! A training job resumes its run's checkpoint when there is one. It asks for SIGTERM some
//! time before its limit (`--signal=TERM@S`); the trainer then checkpoints and returns, and
//! the script requeues the job (`scontrol requeue`), which resumes bit for bit. Evaluations
//! wait for their training with `--dependency=afterok`; a last job (`tables`) writes the
//! tables once everything succeeded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::executor::{Executor, Outcome};
use super::requests::{EvalRequest, TrainRequest};
use super::{err, io};
use crate::cli::CliError;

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

/// What sbatch, squeue, sacct and scancel do; [`Sbatch`] runs them, tests use a fake.
pub trait Scheduler {
    /// Submits `script` to start after `after` succeeded; the job id.
    fn submit(&mut self, script: &Path, after: &[String]) -> Result<String, String>;
    /// `squeue -h -o '%i|%T|%r'`: the scheduler's live jobs.
    fn queue(&mut self) -> Result<String, String>;
    /// `sacct -n -P -X -o JobID,State,ExitCode -j IDS` (`None` without accounting).
    fn accounting(&mut self, ids: &[String]) -> Option<String>;
    /// `scancel ID`.
    fn cancel(&mut self, id: &str) -> Result<(), String>;
}

/// The real scheduler commands.
pub struct Sbatch;

fn command_out(cmd: &str, args: &[String]) -> Result<String, String> {
    let o = std::process::Command::new(cmd)
        .args(args)
        .output()
        .map_err(|e| format!("{cmd}: {e}"))?;
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).into_owned())
    } else {
        Err(format!(
            "{cmd} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

impl Scheduler for Sbatch {
    fn submit(&mut self, script: &Path, after: &[String]) -> Result<String, String> {
        let mut args = vec!["--parsable".to_string()];
        if !after.is_empty() {
            args.push(format!("--dependency=afterok:{}", after.join(":")));
        }
        args.push(script.display().to_string());
        let out = command_out("sbatch", &args)?;
        // `--parsable` prints `id` or `id;cluster`.
        let id = out.trim().split(';').next().unwrap_or("").to_string();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit() || c == '_') {
            return Err(format!("sbatch printed `{}`, not a job id", out.trim()));
        }
        Ok(id)
    }

    fn queue(&mut self) -> Result<String, String> {
        command_out("squeue", &["-h".into(), "-o".into(), "%i|%T|%r".into()])
    }

    fn accounting(&mut self, ids: &[String]) -> Option<String> {
        if ids.is_empty() {
            return None;
        }
        let args = [
            "-n",
            "-P",
            "-X",
            "-o",
            "JobID,State,ExitCode",
            "-j",
            &ids.join(","),
        ];
        command_out("sacct", &args.map(String::from)).ok()
    }

    fn cancel(&mut self, id: &str) -> Result<(), String> {
        command_out("scancel", &[id.to_string()]).map(|_| ())
    }
}

/// A live job: state and reason as squeue prints them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Live {
    /// PENDING, RUNNING, ...
    pub state: String,
    /// Why it waits (`Dependency`, `Resources`, `BeginTime`, ...) or `None`.
    pub reason: String,
}

/// squeue's `%i|%T|%r` lines by job id.
pub fn parse_squeue(text: &str) -> BTreeMap<String, Live> {
    text.lines()
        .filter_map(|l| {
            let mut f = l.trim().split('|');
            let id = f.next()?.trim();
            let state = f.next()?.trim();
            (!id.is_empty()).then(|| {
                let reason = f.next().unwrap_or("").trim().to_string();
                (
                    id.to_string(),
                    Live {
                        state: state.into(),
                        reason,
                    },
                )
            })
        })
        .collect()
}

/// sacct's `JobID|State|ExitCode` lines by job id (state, exit code).
pub fn parse_sacct(text: &str) -> BTreeMap<String, (String, String)> {
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.trim().split('|').collect();
            (f.len() >= 3 && !f[0].is_empty()).then(|| {
                // `CANCELLED by 0` -> `CANCELLED`.
                let state = f[1].split_whitespace().next().unwrap_or("").to_string();
                (f[0].to_string(), (state, f[2].to_string()))
            })
        })
        .collect()
}

/// True for a job that will still run (or runs): not one that has ended, nor one whose
/// dependency failed (it would wait forever).
pub fn is_live(l: &Live) -> bool {
    let ended = matches!(
        l.state.as_str(),
        "COMPLETED"
            | "FAILED"
            | "CANCELLED"
            | "TIMEOUT"
            | "OUT_OF_MEMORY"
            | "NODE_FAIL"
            | "BOOT_FAIL"
            | "DEADLINE"
            | "PREEMPTED"
            | "SPECIAL_EXIT"
            | "REVOKED"
    );
    !ended && l.reason != "DependencyNeverSatisfied"
}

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
        after: &[String],
    ) -> Result<String, CliError> {
        let sh = self.dir.join(format!("{task}.sh"));
        std::fs::write(&sh, script).map_err(io(&sh))?;
        let rc = self.dir.join(format!("{task}.rc"));
        let _ = std::fs::remove_file(&rc);
        let attempt = self.entry(task).map(|e| e.attempt + 1).unwrap_or(1);
        let id = self
            .sched
            .submit(&sh, after)
            .map_err(|e| err(format!("{task}: {e}")))?;
        let e = Entry {
            task: task.into(),
            job_id: id.clone(),
            command: command.into(),
            attempt,
            budget,
        };
        let p = self.dir.join(format!("{task}.json"));
        std::fs::write(&p, serde_json::to_string_pretty(&e).unwrap_or_default()).map_err(io(&p))?;
        let _ = self.queue();
        if let Some(q) = self.queue.as_mut() {
            q.insert(
                id.clone(),
                Live {
                    state: "PENDING".into(),
                    reason: String::new(),
                },
            );
        }
        Ok(id)
    }

    /// Cancels job `id`.
    pub fn cancel(&mut self, id: &str) {
        let _ = self.sched.cancel(id);
        if let Some(q) = self.queue.as_mut() {
            q.remove(id);
        }
    }
}

/// Single-quotes `s` for bash.
fn q(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./:=,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

fn header(o: &SlurmOptions, task: &str, jobs: &Path, train: bool) -> String {
    let mut h = format!(
        "#!/bin/bash\n#SBATCH --job-name=vxs-{task}\n#SBATCH --output={out}\n\
         #SBATCH --open-mode=append\n#SBATCH --chdir={chdir}\n#SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task={cpus}\n",
        out = jobs.join(format!("{task}.out")).display(),
        chdir = o.chdir.display(),
        cpus = o.cpus,
    );
    for (flag, v) in [
        ("mem", &o.mem),
        ("time", &o.time),
        ("partition", &o.partition),
        ("account", &o.account),
    ] {
        if let Some(v) = v {
            h += &format!("#SBATCH --{flag}={v}\n");
        }
    }
    h += "#SBATCH --requeue\n";
    if train {
        h += &format!("#SBATCH --signal=TERM@{}\n", o.term_before);
    }
    h += &format!(
        "# Written by `vxs experiment --executor slurm`.\n\
         trap 'echo \"vxs job: SIGTERM\"' TERM\n\
         echo \"vxs job $SLURM_JOB_ID (restart ${{SLURM_RESTART_COUNT:-0}}) on $(hostname) at $(date -u +%FT%TZ)\"\n\
         export VXS_STOP_AT_CHECKPOINT=1\nvxs={}\nrcfile={}\n",
        q(&o.vxs.display().to_string()),
        q(&jobs.join(format!("{task}.rc")).display().to_string()),
    );
    h
}

fn srun(o: &SlurmOptions, argv: &[String]) -> String {
    let args: Vec<String> = argv.iter().map(|a| q(a)).collect();
    format!(
        "srun --ntasks=1 --cpus-per-task={} \"$vxs\" {}",
        o.cpus,
        args.join(" ")
    )
}

/// The batch script of training `t`: resume when there is a checkpoint, train, and requeue
/// when the trainer stopped on SIGTERM before the budget.
pub fn train_script(o: &SlurmOptions, t: &TrainRequest, jobs: &Path) -> String {
    let mut s = header(o, &t.task(), jobs, true);
    s += &format!(
        "run={}\nresume=\nif [ -f \"$run/checkpoint/checkpoint.json\" ]; then\n    resume=--resume\n\
         elif [ -f \"$run/log.jsonl\" ]; then\n    \
         # Died before its first checkpoint: keep that log aside, start afresh.\n    \
         mv \"$run/log.jsonl\" \"$run/log.jsonl.no-checkpoint-$(date +%s)\"\nfi\n\
         {} $resume\nrc=$?\n\
         steps=$(sed -n 's/.*\"env_steps\": *\\([0-9][0-9]*\\).*/\\1/p' \"$run/checkpoint/checkpoint.json\" 2>/dev/null | head -n 1)\n\
         steps=${{steps:-0}}\n\
         if [ \"$rc\" -eq 0 ] && [ \"$steps\" -lt {budget} ]; then\n    \
         echo \"vxs job: stopped at $steps of {budget} env steps (checkpoint written); requeueing\"\n    \
         echo \"requeued at $steps env steps\" > \"$rcfile\"\n    \
         scontrol requeue \"$SLURM_JOB_ID\" && sleep 60\n    \
         exit 75\nfi\n\
         echo \"exit status $rc at $steps env steps\" > \"$rcfile\"\nexit \"$rc\"\n",
        q(&t.dir.display().to_string()),
        srun(o, &t.argv()),
        budget = t.budget,
    );
    s
}

/// The batch script of evaluation `e`.
pub fn eval_script(o: &SlurmOptions, e: &EvalRequest, jobs: &Path) -> String {
    let mut s = header(o, &e.task(), jobs, false);
    s += &format!(
        "{}\nrc=$?\necho \"exit status $rc\" > \"$rcfile\"\nexit \"$rc\"\n",
        srun(o, &e.argv())
    );
    s
}

/// The batch script of the last job: `vxs experiment` on the finished runs writes the tables.
pub fn tables_script(o: &SlurmOptions, experiment_argv: &[String], jobs: &Path) -> String {
    let mut s = header(o, "tables", jobs, false);
    let args: Vec<String> = experiment_argv.iter().map(|a| q(a)).collect();
    s += &format!(
        "\"$vxs\" {} --executor local\nrc=$?\necho \"exit status $rc\" > \"$rcfile\"\nexit \"$rc\"\n",
        args.join(" ")
    );
    s
}

/// The Slurm executor.
pub struct Slurm {
    o: SlurmOptions,
    jobs: Jobs,
    experiment_argv: Vec<String>,
    submitted: usize,
    failures: Vec<(String, String)>,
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
        })
    }

    /// Records why the previous job of `task` ended without its result.
    fn note_failure(&mut self, task: &str) {
        if let Some(why) = self.jobs.ended_reason(task) {
            eprintln!("{task}: previous attempt failed ({why}); resubmitting");
            self.failures.push((task.to_string(), why));
        }
    }

    fn submit(
        &mut self,
        task: &str,
        script: String,
        command: String,
        budget: Option<u64>,
        after: &[String],
    ) -> Result<Outcome, CliError> {
        let id = self.jobs.submit(task, &script, &command, budget, after)?;
        self.submitted += 1;
        let dep = if after.is_empty() {
            String::new()
        } else {
            format!(" after {}", after.join(","))
        };
        println!("{task}: submitted job {id}{dep}: {command}");
        Ok(Outcome::Queued(id))
    }
}

impl Executor for Slurm {
    fn train(&mut self, t: &TrainRequest, _resume: bool) -> Result<Outcome, CliError> {
        let task = t.task();
        if let Some(id) = self.jobs.live(&task)? {
            return Ok(Outcome::Queued(id));
        }
        self.note_failure(&task);
        let script = train_script(&self.o, t, &self.jobs.dir);
        self.submit(&task, script, t.command(), Some(t.budget), &[])
    }

    fn eval(&mut self, e: &EvalRequest, after: &[String]) -> Result<Outcome, CliError> {
        let task = e.task();
        if let Some(id) = self.jobs.live(&task)? {
            return Ok(Outcome::Queued(id));
        }
        self.note_failure(&task);
        let script = eval_script(&self.o, e, &self.jobs.dir);
        self.submit(&task, script, e.command(), None, after)
    }

    fn live_job(&mut self, task: &str) -> Result<Option<String>, CliError> {
        self.jobs.live(task)
    }

    fn ended_job(&mut self, task: &str) -> bool {
        self.jobs.entry(task).is_some() && matches!(self.jobs.live(task), Ok(None))
    }

    fn finish(&mut self, waiting: &[String]) -> Result<(), CliError> {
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
        let script = tables_script(&self.o, &self.experiment_argv, &self.jobs.dir);
        let cmd = super::shell(&self.experiment_argv);
        self.submit("tables", script, cmd, None, waiting)?;
        Ok(())
    }

    fn failures(&self) -> Vec<(String, String)> {
        self.failures.clone()
    }
}
