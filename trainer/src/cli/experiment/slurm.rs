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
    /// Submits `script` to start once `dependency` holds (an sbatch `--dependency` value:
    /// `afterok:12:13_2`, `aftercorr:12`); the job id (of an array: the array's).
    fn submit(&mut self, script: &Path, dependency: Option<&str>) -> Result<String, String>;
    /// `squeue -h -r -o '%i|%T|%r'`: the scheduler's live jobs, one line per array task
    /// (`12_3`).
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
    fn submit(&mut self, script: &Path, dependency: Option<&str>) -> Result<String, String> {
        let mut args = vec!["--parsable".to_string()];
        if let Some(d) = dependency {
            args.push(format!("--dependency={d}"));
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
        command_out(
            "squeue",
            &["-h".into(), "-r".into(), "-o".into(), "%i|%T|%r".into()],
        )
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

/// `0-3,5,7-8`: the sbatch `--array` value of `indices`.
pub fn array_spec(indices: &[u32]) -> String {
    let mut v = indices.to_vec();
    v.sort_unstable();
    v.dedup();
    let mut parts = vec![];
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j + 1 < v.len() && v[j + 1] == v[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            v[i].to_string()
        } else {
            format!("{}-{}", v[i], v[j])
        });
        i = j + 1;
    }
    parts.join(",")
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

/// The `#SBATCH` lines after the name and output: working directory and resources, the
/// same for every task of a kind (the key that groups tasks into arrays).
fn resources(o: &SlurmOptions, train: bool) -> String {
    let mut h = format!(
        "#SBATCH --open-mode=append\n#SBATCH --chdir={chdir}\n#SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task={cpus}\n",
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
    h
}

fn header(o: &SlurmOptions, task: &str, jobs: &Path, train: bool) -> String {
    let mut h = format!(
        "#!/bin/bash\n#SBATCH --job-name=vxs-{task}\n#SBATCH --output={out}\n{res}",
        out = jobs.join(format!("{task}.out")).display(),
        res = resources(o, train),
    );
    // In an array the task's own id is `<array>_<index>` (`SLURM_JOB_ID` of the last task
    // is the array's, which would requeue them all).
    h += &format!(
        "# Written by `vxs experiment --executor slurm`.\n\
         trap 'echo \"vxs job: SIGTERM\"' TERM\n\
         job=$SLURM_JOB_ID\n\
         if [ -n \"${{SLURM_ARRAY_JOB_ID:-}}\" ]; then job=${{SLURM_ARRAY_JOB_ID}}_$SLURM_ARRAY_TASK_ID; fi\n\
         echo \"vxs job $job (restart ${{SLURM_RESTART_COUNT:-0}}) on $(hostname) at $(date -u +%FT%TZ)\"\n\
         export VXS_STOP_AT_CHECKPOINT=1\nvxs={}\nrcfile={}\n",
        q(&o.vxs.display().to_string()),
        q(&jobs.join(format!("{task}.rc")).display().to_string()),
    );
    h
}

/// The submitted script of array `name`: task `SLURM_ARRAY_TASK_ID` looks its task up in
/// the manifest `name.tasks` and runs that task's script, output appended to its `.out`.
pub fn array_script(
    o: &SlurmOptions,
    name: &str,
    train: bool,
    indices: &[u32],
    jobs: &Path,
) -> String {
    let kind = if train { "train" } else { "eval" };
    format!(
        "#!/bin/bash\n#SBATCH --job-name=vxs-{kind}\n#SBATCH --output={out}\n{res}\
         #SBATCH --array={spec}\n\
         # Written by `vxs experiment --executor slurm`: array task N runs the task on the line\n\
         # `N TASK COMMAND` of the manifest, by its script jobs/TASK.sh (output: jobs/TASK.out).\n\
         jobs={jobs}\nmanifest=\"$jobs\"/{name}.tasks\n\
         task=$(awk -v i=\"$SLURM_ARRAY_TASK_ID\" '$1 == i {{ print $2; exit }}' \"$manifest\")\n\
         if [ -z \"$task\" ]; then\n    \
         echo \"vxs job: no task $SLURM_ARRAY_TASK_ID in $manifest\"\n    exit 1\nfi\n\
         echo \"array task $SLURM_ARRAY_TASK_ID: $task\"\n\
         exec bash \"$jobs/$task.sh\" >> \"$jobs/$task.out\" 2>&1\n",
        out = jobs.join(format!("{name}.out")).display(),
        res = resources(o, train),
        spec = array_spec(indices),
        jobs = q(&jobs.display().to_string()),
    )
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
         scontrol requeue \"$job\" && sleep 60\n    \
         exit 75\nfi\n\
         echo \"exit status $rc at $steps env steps\" > \"$rcfile\"\nexit \"$rc\"\n",
        q(&t.dir.display().to_string()),
        srun(o, &t.argv()),
        budget = t.budget,
    );
    s
}

/// The batch script of evaluation `e`: `vxs eval` into the staging directory, whose files
/// then move into place with `metrics.json` last (its presence means a finished
/// evaluation). On SIGTERM the partial files are dropped and the job requeues itself, at
/// most twice (an evaluation has nothing to resume; it starts over).
pub fn eval_script(o: &SlurmOptions, e: &EvalRequest, jobs: &Path) -> String {
    let mut s = header(o, &e.task(), jobs, false);
    s += &format!(
        "out={out}\nstage={stage}\nrm -rf \"$stage\"\n{cmd}\nrc=$?\n\
         if [ \"$rc\" -eq 0 ]; then\n    \
         mkdir -p \"$out\" || rc=1\n    \
         for f in \"$stage\"/*; do\n        \
         if [ \"$rc\" -eq 0 ] && [ \"${{f##*/}}\" != metrics.json ]; then mv -f \"$f\" \"$out/\" || rc=1; fi\n    \
         done\n    \
         if [ \"$rc\" -eq 0 ]; then mv -f \"$stage/metrics.json\" \"$out/metrics.json\" || rc=1; fi\n\
         fi\n\
         rm -rf \"$stage\"\n\
         if [ \"$rc\" -eq 143 ] && [ \"${{SLURM_RESTART_COUNT:-0}}\" -lt 2 ]; then\n    \
         echo \"vxs job: SIGTERM during the evaluation (nothing kept); requeueing\"\n    \
         echo \"requeued after SIGTERM\" > \"$rcfile\"\n    \
         scontrol requeue \"$job\" && sleep 60\n    \
         exit 75\nfi\n\
         echo \"exit status $rc\" > \"$rcfile\"\nexit \"$rc\"\n",
        out = q(&e.dir.display().to_string()),
        stage = q(&e.stage().display().to_string()),
        cmd = srun(o, &e.argv_into(&e.stage())),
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
