//! The batch scripts: `#SBATCH` headers, the array script and each task's script.

use std::path::Path;

use super::scheduler::array_spec;
use super::SlurmOptions;
use crate::cli::experiment::quote as q;
use crate::cli::experiment::requests::{EvalRequest, TrainRequest};

/// The `#SBATCH` lines after the name and output: working directory and resources, the
/// same for every task of a kind (the key that groups tasks into arrays).
pub(super) fn resources(o: &SlurmOptions, train: bool) -> String {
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

pub(super) fn header(o: &SlurmOptions, task: &str, jobs: &Path, train: bool) -> String {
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

pub(super) fn srun(o: &SlurmOptions, argv: &[String]) -> String {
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
