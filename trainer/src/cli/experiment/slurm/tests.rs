//! The Slurm executor against a fake scheduler, its batch scripts under bash, and the
//! status report.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use super::super::executor::{Executor, Outcome};
use super::super::requests::{EvalRequest, TrainRequest};
use super::super::slurm::*;
use super::super::status::{classify, report, Facts, State};
use super::super::time_limit_secs;
use crate::experiment::agent;
use crate::sim::BuiltinEnv;

/// A scheduler that records submissions and answers squeue from a table the test edits.
#[derive(Default)]
struct FakeState {
    next: u32,
    /// (script file name, dependency).
    submitted: Vec<(String, Option<String>)>,
    queue: BTreeMap<String, Live>,
    cancelled: Vec<String>,
}

#[derive(Clone, Default)]
struct Fake(Rc<RefCell<FakeState>>);

/// The indices of an `--array` value such as `0-2,5`.
fn expand(spec: &str) -> Vec<u32> {
    spec.split(',')
        .flat_map(|p| match p.split_once('-') {
            Some((a, b)) => (a.parse().unwrap()..=b.parse().unwrap()).collect::<Vec<u32>>(),
            None => vec![p.parse().unwrap()],
        })
        .collect()
}

impl Scheduler for Fake {
    fn submit(&mut self, script: &Path, dependency: Option<&str>) -> Result<String, String> {
        let mut s = self.0.borrow_mut();
        s.next += 1;
        let id = s.next.to_string();
        let name = script.file_name().unwrap().to_string_lossy().into_owned();
        s.submitted.push((name, dependency.map(String::from)));
        let reason = if dependency.is_none() {
            ""
        } else {
            "Dependency"
        };
        let text = std::fs::read_to_string(script).unwrap();
        let ids: Vec<String> = match text
            .lines()
            .find_map(|l| l.strip_prefix("#SBATCH --array="))
        {
            Some(spec) => expand(spec).iter().map(|i| format!("{id}_{i}")).collect(),
            None => vec![id.clone()],
        };
        for i in ids {
            s.queue.insert(
                i,
                Live {
                    state: "PENDING".into(),
                    reason: reason.into(),
                },
            );
        }
        Ok(id)
    }
    fn queue(&mut self) -> Result<String, String> {
        let s = self.0.borrow();
        Ok(s.queue
            .iter()
            .map(|(id, l)| format!("{id}|{}|{}\n", l.state, l.reason))
            .collect())
    }
    fn accounting(&mut self, _ids: &[String]) -> Option<String> {
        None
    }
    fn cancel(&mut self, id: &str) -> Result<(), String> {
        let mut s = self.0.borrow_mut();
        s.queue.remove(id);
        s.cancelled.push(id.into());
        Ok(())
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vxs-experiment-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn options() -> SlurmOptions {
    SlurmOptions {
        partition: Some("cpu".into()),
        time: Some("02:00:00".into()),
        cpus: 4,
        mem: Some("8G".into()),
        account: Some("proj".into()),
        term_before: 300,
        vxs: "/opt/vxs/bin/vxs".into(),
        chdir: "/home/me/work".into(),
    }
}

fn train(out: &Path, seed: u64) -> TrainRequest {
    TrainRequest {
        spec: agent("sac").unwrap(),
        env: crate::sim::BuiltinEnv::Complex,
        seed,
        budget: 500,
        preset: "debug".into(),
        config: None,
        dir: out.join("runs").join(format!("sac-s{seed}")),
    }
}

fn eval(out: &Path, seed: u64) -> EvalRequest {
    EvalRequest {
        subject: format!("sac-s{seed}"),
        policy: format!(
            "checkpoint:{}",
            out.join(format!("runs/sac-s{seed}")).display()
        ),
        env: BuiltinEnv::Complex,
        pert: None,
        episodes: 3,
        seed: 100_000,
        max_steps: 200,
        dir: out.join(format!("eval/sac-s{seed}/complex")),
    }
}

fn bash_syntax_ok(script: &str, dir: &Path) {
    let p = dir.join("check.sh");
    std::fs::write(&p, script).unwrap();
    if let Ok(o) = std::process::Command::new("bash")
        .arg("-n")
        .arg(&p)
        .output()
    {
        assert!(
            o.status.success(),
            "{}\n{script}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn batch_scripts_hold_the_resources_the_command_and_the_requeue() {
    let d = tmp("scripts");
    let out = PathBuf::from("suite");
    let jobs = out.join("jobs");
    let t = train_script(&options(), &train(&out, 1), &jobs);
    for want in [
        "#!/bin/bash\n",
        "#SBATCH --job-name=vxs-train-sac-s1\n",
        "#SBATCH --output=suite/jobs/train-sac-s1.out\n",
        "#SBATCH --open-mode=append\n",
        "#SBATCH --chdir=/home/me/work\n",
        "#SBATCH --cpus-per-task=4\n",
        "#SBATCH --mem=8G\n",
        "#SBATCH --time=02:00:00\n",
        "#SBATCH --partition=cpu\n",
        "#SBATCH --account=proj\n",
        "#SBATCH --requeue\n",
        "#SBATCH --signal=TERM@300\n",
        "export VXS_STOP_AT_CHECKPOINT=1\n",
        "vxs=/opt/vxs/bin/vxs\n",
        "run=suite/runs/sac-s1\n",
        "resume=--resume",
        "srun --ntasks=1 --cpus-per-task=4 \"$vxs\" train --agent sac --env complex \
         --preset debug --seed 1 --steps 500 --out suite/runs/sac-s1 $resume\n",
        "[ \"$steps\" -lt 500 ]",
        "scontrol requeue \"$job\"",
        "job=${SLURM_ARRAY_JOB_ID}_$SLURM_ARRAY_TASK_ID",
        "> \"$rcfile\"",
    ] {
        assert!(t.contains(want), "missing `{want}` in\n{t}");
    }
    // Every #SBATCH line comes before the first command (sbatch stops reading there).
    let first_cmd = t.lines().position(|l| l.starts_with("trap")).unwrap();
    assert!(t.lines().skip(first_cmd).all(|l| !l.starts_with("#SBATCH")));
    bash_syntax_ok(&t, &d);
    let mut bare = options();
    (bare.mem, bare.time, bare.partition, bare.account) = (None, None, None, None);
    let e = eval_script(&bare, &eval(&out, 1), &jobs);
    assert!(
        !e.contains("--signal") && !e.contains("--mem") && !e.contains("--time"),
        "{e}"
    );
    assert!(
        e.contains(
            "\"$vxs\" eval --env complex --policy checkpoint:suite/runs/sac-s1 \
                    --episodes 3 --seed 100000 --max-steps 200 \
                    --out suite/eval/sac-s1/.complex.partial\n"
        ),
        "{e}"
    );
    assert!(e.contains("out=suite/eval/sac-s1/complex\n"), "{e}");
    bash_syntax_ok(&e, &d);
    let argv: Vec<String> = ["experiment", "--suite", "main", "--out", "suite"]
        .map(String::from)
        .to_vec();
    let tb = tables_script(&bare, &argv, &jobs);
    assert!(
        tb.contains("\"$vxs\" experiment --suite main --out suite --executor local\n"),
        "{tb}"
    );
    bash_syntax_ok(&tb, &d);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn scheduler_output_parses() {
    let q = parse_squeue(
        "12|RUNNING|None\n13|PENDING|Dependency\n\n14|PENDING|DependencyNeverSatisfied\n",
    );
    assert_eq!(q.len(), 3);
    assert_eq!(q["12"].state, "RUNNING");
    assert!(is_live(&q["12"]) && is_live(&q["13"]));
    assert!(!is_live(&q["14"]));
    assert!(!is_live(&Live {
        state: "TIMEOUT".into(),
        reason: String::new()
    }));
    let a = parse_sacct("12|COMPLETED|0:0\n13|CANCELLED by 0|0:15\nbad line\n");
    assert_eq!(a["12"], ("COMPLETED".into(), "0:0".into()));
    assert_eq!(a["13"].0, "CANCELLED");
    assert_eq!(a.len(), 2);
    assert_eq!(time_limit_secs("02:00:00"), Some(7200));
    assert_eq!(time_limit_secs("1-00:30"), Some(86_400 + 1800));
    assert_eq!(time_limit_secs("90"), Some(5400));
    assert_eq!(time_limit_secs("2:x"), None);
}

fn entry(out: &Path, task: &str) -> Entry {
    let p = out.join("jobs").join(format!("{task}.json"));
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn a_second_call_resubmits_only_what_is_missing() {
    let out = tmp("resubmit");
    let fake = Fake::default();
    let mk = |fake: &Fake| {
        Slurm::new(
            options_here(&out),
            &out,
            vec!["experiment".into()],
            Box::new(fake.clone()),
        )
        .unwrap()
    };
    let mut s = mk(&fake);
    let mut ids = vec![];
    for seed in 0..3 {
        match s.train(&train(&out, seed), false).unwrap() {
            Outcome::Queued(id) => ids.push(id),
            o => panic!("{o:?}"),
        }
    }
    // Nothing is submitted before `finish`: placeholders until then.
    assert_eq!(ids, ["@train-sac-s0", "@train-sac-s1", "@train-sac-s2"]);
    assert_eq!(s.live_job("train-sac-s1").unwrap(), Some(ids[1].clone()));
    assert!(fake.0.borrow().submitted.is_empty());
    // The evaluations of seeds 0 and 2 wait for their trainings.
    assert_eq!(
        s.eval(&eval(&out, 0), &ids[..1]).unwrap(),
        Outcome::Queued("@eval-sac-s0-complex".into())
    );
    s.eval(&eval(&out, 2), &ids[2..]).unwrap();
    let mut waiting = ids.clone();
    waiting.extend(["@eval-sac-s0-complex".into(), "@eval-sac-s2-complex".into()]);
    s.finish(&waiting).unwrap();
    let jobs = out.join("jobs");
    {
        // One array of the three trainings, one of the two evaluations (task i after
        // training task i), the tables after both arrays.
        let f = fake.0.borrow();
        assert_eq!(
            f.submitted,
            [
                ("array-1.sh".into(), None),
                ("array-2.sh".into(), Some("aftercorr:1".into())),
                ("tables.sh".into(), Some("afterok:1:2".into())),
            ]
        );
    }
    let a1 = std::fs::read_to_string(jobs.join("array-1.sh")).unwrap();
    assert!(a1.contains("#SBATCH --array=0-2\n"), "{a1}");
    assert!(a1.contains("#SBATCH --signal=TERM@300\n"), "{a1}");
    let a2 = std::fs::read_to_string(jobs.join("array-2.sh")).unwrap();
    assert!(a2.contains("#SBATCH --array=0,2\n"), "{a2}");
    let m2 = std::fs::read_to_string(jobs.join("array-2.tasks")).unwrap();
    assert!(
        m2.starts_with("0 eval-sac-s0-complex vxs eval --env complex"),
        "{m2}"
    );
    assert!(m2.contains("\n2 eval-sac-s2-complex vxs eval "), "{m2}");
    assert_eq!(entry(&out, "train-sac-s1").job_id, "1_1");
    assert_eq!(
        entry(&out, "train-sac-s1").array.as_deref(),
        Some("array-1")
    );
    assert_eq!(entry(&out, "eval-sac-s2-complex").job_id, "2_2");
    assert!(jobs.join("train-sac-s1.sh").is_file());
    // Training 0 and its evaluation finished; training 1 failed; 2 still runs.
    {
        let mut f = fake.0.borrow_mut();
        for id in ["1_0", "2_0", "1_1"] {
            f.queue.remove(id);
        }
        f.queue.get_mut("1_2").unwrap().state = "RUNNING".into();
    }
    std::fs::write(
        jobs.join("train-sac-s1.rc"),
        "exit status 1 at 0 env steps\n",
    )
    .unwrap();
    std::fs::write(jobs.join("train-sac-s1.out"), "start\nError: boom\n").unwrap();
    // The runner asks again only about the unfinished runs (seed 0 is done).
    let mut s = mk(&fake);
    assert_eq!(s.live_job("train-sac-s2").unwrap(), Some("1_2".into()));
    assert_eq!(
        s.train(&train(&out, 2), false).unwrap(),
        Outcome::Queued("1_2".into())
    );
    assert!(!s.ended_job("train-sac-s2"));
    assert_eq!(s.live_job("train-sac-s1").unwrap(), None);
    assert!(s.ended_job("train-sac-s1"));
    assert_eq!(
        s.train(&train(&out, 1), false).unwrap(),
        Outcome::Queued("@train-sac-s1".into())
    );
    s.eval(&eval(&out, 1), &["@train-sac-s1".into()]).unwrap();
    let fails = s.failures();
    assert_eq!(fails.len(), 1);
    assert_eq!(fails[0].0, "train-sac-s1");
    assert!(fails[0].1.contains("exit status 1") && fails[0].1.contains("Error: boom"));
    // The tables job (3) waits for a job that was replaced: a new one replaces it. Only
    // the missing run goes into a new array (of one task).
    s.finish(&[
        "1_2".into(),
        "2_2".into(),
        "@train-sac-s1".into(),
        "@eval-sac-s1-complex".into(),
    ])
    .unwrap();
    {
        let f = fake.0.borrow();
        assert_eq!(f.cancelled, ["3"]);
        assert_eq!(
            f.submitted[3..],
            [
                ("array-3.sh".into(), None),
                ("array-4.sh".into(), Some("aftercorr:4".into())),
                ("tables.sh".into(), Some("afterok:1_2:2_2:4:5".into())),
            ]
        );
    }
    let a3 = std::fs::read_to_string(jobs.join("array-3.sh")).unwrap();
    assert!(a3.contains("#SBATCH --array=0\n"), "{a3}");
    let m3 = std::fs::read_to_string(jobs.join("array-3.tasks")).unwrap();
    assert_eq!(m3.lines().count(), 1);
    assert!(m3.starts_with("0 train-sac-s1 vxs train "), "{m3}");
    let e = entry(&out, "train-sac-s1");
    assert_eq!(
        (e.job_id.as_str(), e.attempt, e.budget, e.array.as_deref()),
        ("4_0", 2, Some(500), Some("array-3"))
    );
    // The training of seed 1 had index 1 in array 1 and has 0 in array 3: its
    // evaluation follows the new index.
    assert_eq!(entry(&out, "eval-sac-s1-complex").job_id, "5_0");
    // The old rc file went with the resubmission.
    assert!(!jobs.join("train-sac-s1.rc").exists());
    // A third call with nothing new keeps that tables job; an array task whose
    // dependency can never be met is cancelled (that task only) and counts as gone.
    fake.0.borrow_mut().queue.insert(
        "2_2".into(),
        Live {
            state: "PENDING".into(),
            reason: "DependencyNeverSatisfied".into(),
        },
    );
    let mut s = mk(&fake);
    assert_eq!(s.live_job("train-sac-s1").unwrap(), Some("4_0".into()));
    assert_eq!(s.live_job("eval-sac-s2-complex").unwrap(), None);
    assert_eq!(fake.0.borrow().cancelled, ["3", "2_2"]);
    s.finish(&["4_0".into(), "5_0".into()]).unwrap();
    assert_eq!(fake.0.borrow().submitted.len(), 6);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn array_ids_and_specs() {
    assert_eq!(array_spec(&[0, 1, 2]), "0-2");
    assert_eq!(array_spec(&[5, 0, 2, 3]), "0,2-3,5");
    assert_eq!(array_spec(&[7]), "7");
    assert_eq!(split_task_id("12_3"), Some(("12", 3)));
    assert_eq!(split_task_id("12"), None);
    assert_eq!(split_task_id("@train-sac-s0"), None);
    assert_eq!(split_task_id("x_1"), None);
    let q = parse_squeue("12_0|RUNNING|None\n12_1|PENDING|Resources\n");
    assert!(is_live(&q["12_1"]));
}

/// Runs `script` with bash in `dir`, with `env` and fake `srun` / `scontrol` first on
/// the PATH; the exit code.
fn run_bash(dir: &Path, script: &str, env: &[(&str, &str)]) -> Option<i32> {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let p = dir.join("run.sh");
    std::fs::write(&p, script).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let o = std::process::Command::new("bash")
        .arg(&p)
        .current_dir(dir)
        .env("PATH", path)
        .envs(env.iter().copied())
        .output()
        .ok()?;
    o.status.code()
}

fn fake_tool(dir: &Path, name: &str, body: &str) {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join("bin").join(name);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, format!("#!/bin/bash\n{body}\n")).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
}

#[test]
fn an_array_task_runs_the_script_of_its_manifest_line() {
    let d = tmp("array-run");
    let jobs = d.join("jobs");
    std::fs::create_dir_all(&jobs).unwrap();
    for t in ["train-a", "train-b"] {
        std::fs::write(jobs.join(format!("{t}.sh")), format!("echo ran {t}\n")).unwrap();
    }
    std::fs::write(
        jobs.join("array-1.tasks"),
        "0 train-a vxs train a\n3 train-b vxs train b\n",
    )
    .unwrap();
    let sh = array_script(&options(), "array-1", true, &[0, 3], &jobs);
    assert!(sh.contains("#SBATCH --array=0,3\n"), "{sh}");
    assert!(sh.contains("#SBATCH --job-name=vxs-train\n"), "{sh}");
    let first_cmd = sh.lines().position(|l| l.starts_with("jobs=")).unwrap();
    assert!(sh
        .lines()
        .skip(first_cmd)
        .all(|l| !l.starts_with("#SBATCH")));
    if run_bash(&d, &sh, &[("SLURM_ARRAY_TASK_ID", "3")]).is_none() {
        return; // no bash
    }
    let b = std::fs::read_to_string(jobs.join("train-b.out")).unwrap();
    assert_eq!(b, "ran train-b\n");
    assert!(!jobs.join("train-a.out").exists());
    // An index the manifest lacks fails.
    assert_eq!(run_bash(&d, &sh, &[("SLURM_ARRAY_TASK_ID", "1")]), Some(1));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_evaluation_job_publishes_metrics_last_and_drops_an_interrupted_one() {
    let d = tmp("eval-stage");
    let jobs = d.join("jobs");
    std::fs::create_dir_all(&jobs).unwrap();
    let e = eval(&d, 0);
    let sh = eval_script(&options(), &e, &jobs);
    let env = [
        ("SLURM_JOB_ID", "9"),
        ("SLURM_ARRAY_JOB_ID", "7"),
        ("SLURM_ARRAY_TASK_ID", "3"),
    ];
    // srun: writes what `vxs eval --out X` writes into X, then exits with $FAKE_RC.
    fake_tool(
        &d,
        "srun",
        "out=${@: -1}; mkdir -p \"$out\"; echo png > \"$out/trajectories.png\"; \
         echo '{\"episodes\": []}' > \"$out/metrics.json\"; exit ${FAKE_RC:-0}",
    );
    fake_tool(
        &d,
        "scontrol",
        "echo \"$*\" >> \"$(dirname \"$0\")/scontrol.log\"; exit 1",
    );
    let Some(rc) = run_bash(&d, &sh, &env) else {
        return; // no bash
    };
    assert_eq!(rc, 0);
    assert!(e.dir.join("metrics.json").is_file());
    assert!(e.dir.join("trajectories.png").is_file());
    assert!(!e.stage().exists());
    assert_eq!(
        std::fs::read_to_string(jobs.join("eval-sac-s0-complex.rc")).unwrap(),
        "exit status 0\n"
    );
    // SIGTERM (srun 143) after the files were written: nothing is kept, the task
    // asks to be requeued (scontrol fails here, so the job ends with 75).
    std::fs::remove_dir_all(&e.dir).unwrap();
    let mut env2 = env.to_vec();
    env2.push(("FAKE_RC", "143"));
    assert_eq!(run_bash(&d, &sh, &env2), Some(75));
    assert!(!e.dir.join("metrics.json").exists());
    assert!(!e.stage().exists());
    let log = std::fs::read_to_string(d.join("bin/scontrol.log")).unwrap();
    assert_eq!(log, "requeue 7_3\n");
    assert!(std::fs::read_to_string(jobs.join("eval-sac-s0-complex.rc"))
        .unwrap()
        .starts_with("requeued"));
    // After two restarts it gives up (the next call resubmits it).
    env2.push(("SLURM_RESTART_COUNT", "2"));
    assert_eq!(run_bash(&d, &sh, &env2), Some(143));
    assert!(!e.dir.join("metrics.json").exists());
    let _ = std::fs::remove_dir_all(&d);
}

fn options_here(out: &Path) -> SlurmOptions {
    SlurmOptions {
        chdir: out.to_path_buf(),
        ..options()
    }
}

#[test]
fn status_classifies_runs_from_files_and_queue() {
    let live = |state: &str, reason: &str| {
        Some(Live {
            state: state.into(),
            reason: reason.into(),
        })
    };
    let f = Facts {
        progress: Some("env step 340 of 600".into()),
        job: Some(("7".into(), live("RUNNING", "None"))),
        ..Default::default()
    };
    assert_eq!(
        classify(&f),
        State::Running("job 7, env step 340 of 600".into())
    );
    let f = Facts {
        job: Some(("8".into(), live("PENDING", "Dependency"))),
        ..Default::default()
    };
    assert_eq!(
        classify(&f),
        State::Pending("job 8, PENDING Dependency".into())
    );
    let f = Facts {
        done: true,
        job: Some(("8".into(), live("RUNNING", ""))),
        ..Default::default()
    };
    assert_eq!(classify(&f), State::Done);
    let f = Facts {
        ended: Some("job 9 ended, exit status 1".into()),
        resumable: true,
        ..Default::default()
    };
    assert!(matches!(classify(&f), State::Failed(w) if w.contains("exit status 1")));
    let f = Facts {
        resumable: true,
        progress: Some("env step 200 of 600".into()),
        ..Default::default()
    };
    assert!(matches!(classify(&f), State::Stopped(_)));
    assert_eq!(
        classify(&Facts::default()),
        State::Pending("not submitted".into())
    );

    // A suite directory: sac-s0 finished, sac-s1 running, sac-s2 failed, one evaluation
    // waiting for its training.
    let out = tmp("status");
    let ck = |name: &str, steps: u64| {
        let d = out.join("runs").join(name).join("checkpoint");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(
            d.join("checkpoint.json"),
            format!("{{\"counters\": {{\"env_steps\": {steps}}}}}"),
        )
        .unwrap();
    };
    ck("sac-s0", 500);
    ck("sac-s1", 200);
    std::fs::write(
        out.join("runs/sac-s1/log.jsonl"),
        "{\"kind\":\"episode\",\"env_steps\":250}\n{\"kind\":\"episode\",\"env_steps\":340}\n",
    )
    .unwrap();
    std::fs::create_dir_all(out.join("runs/sac-s2")).unwrap();
    let fake = Fake::default();
    let mut s = Slurm::new(options_here(&out), &out, vec![], Box::new(fake.clone())).unwrap();
    for seed in 0..3 {
        s.train(&train(&out, seed), false).unwrap();
    }
    s.eval(&eval(&out, 1), &["@train-sac-s1".into()]).unwrap();
    s.finish(&[]).unwrap();
    {
        let mut f = fake.0.borrow_mut();
        f.queue.remove("1_0");
        f.queue.remove("1_2");
        f.queue.get_mut("1_1").unwrap().state = "RUNNING".into();
    }
    std::fs::write(
        out.join("jobs/train-sac-s2.rc"),
        "exit status 101 at 0 env steps",
    )
    .unwrap();
    std::fs::write(
        out.join("jobs/train-sac-s2.out"),
        "thread 'main' panicked\n",
    )
    .unwrap();
    let before = std::fs::read_dir(out.join("jobs")).unwrap().count();
    let jobs = Jobs::open(&out, Box::new(fake.clone())).unwrap();
    let r = report(&out, Some(jobs));
    let line = |name: &str| {
        r.lines()
            .find(|l| l.split_whitespace().nth(1) == Some(name))
            .unwrap_or_else(|| panic!("no {name} in\n{r}"))
            .to_string()
    };
    assert!(line("sac-s0").ends_with(" done"), "{r}");
    assert!(
        line("sac-s1").contains("running (job 1_1, env step 340 of 500, checkpoint at 200)"),
        "{r}"
    );
    assert!(
        line("sac-s2").contains("failed: job 1_2 ended, exit status 101"),
        "{r}"
    );
    assert!(r.contains("thread 'main' panicked"), "{r}");
    assert!(
        line("sac-s1/complex").contains("pending (job 2_1, PENDING Dependency)"),
        "{r}"
    );
    assert!(r.contains("1 done, 1 failed, 1 pending, 1 running"), "{r}");
    // Nothing was written.
    assert_eq!(std::fs::read_dir(out.join("jobs")).unwrap().count(), before);
    let _ = std::fs::remove_dir_all(&out);
}
