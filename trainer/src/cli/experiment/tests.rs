use super::runner::config_diff;
use super::*;
use crate::config::Config;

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

mod slurm_tests {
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
        /// (script file name, afterok ids).
        submitted: Vec<(String, Vec<String>)>,
        queue: BTreeMap<String, Live>,
        cancelled: Vec<String>,
    }

    #[derive(Clone, Default)]
    struct Fake(Rc<RefCell<FakeState>>);

    impl Scheduler for Fake {
        fn submit(&mut self, script: &Path, after: &[String]) -> Result<String, String> {
            let mut s = self.0.borrow_mut();
            s.next += 1;
            let id = s.next.to_string();
            let name = script.file_name().unwrap().to_string_lossy().into_owned();
            s.submitted.push((name, after.to_vec()));
            let reason = if after.is_empty() { "" } else { "Dependency" };
            s.queue.insert(
                id.clone(),
                Live {
                    state: "PENDING".into(),
                    reason: reason.into(),
                },
            );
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
            "scontrol requeue \"$SLURM_JOB_ID\"",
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
            e.contains("\"$vxs\" eval --env complex --policy checkpoint:suite/runs/sac-s1 \
                        --episodes 3 --seed 100000 --max-steps 200 --out suite/eval/sac-s1/complex\n"),
            "{e}"
        );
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
        assert_eq!(ids, ["1", "2", "3"]);
        // Its evaluation waits for the training.
        assert_eq!(
            s.eval(&eval(&out, 0), &ids[..1]).unwrap(),
            Outcome::Queued("4".into())
        );
        s.finish(&["1".into(), "2".into(), "3".into(), "4".into()])
            .unwrap();
        {
            let f = fake.0.borrow();
            assert_eq!(f.submitted.len(), 5);
            assert_eq!(
                f.submitted[3],
                ("eval-sac-s0-complex.sh".into(), vec!["1".into()])
            );
            assert_eq!(f.submitted[4].0, "tables.sh");
            assert_eq!(f.submitted[4].1.len(), 4);
        }
        // Job 1 and its evaluation finished; job 2 failed; job 3 still runs.
        {
            let mut f = fake.0.borrow_mut();
            f.queue.remove("1");
            f.queue.remove("4");
            f.queue.remove("2");
            f.queue.get_mut("3").unwrap().state = "RUNNING".into();
        }
        let jobs = out.join("jobs");
        std::fs::write(
            jobs.join("train-sac-s1.rc"),
            "exit status 1 at 0 env steps\n",
        )
        .unwrap();
        std::fs::write(jobs.join("train-sac-s1.out"), "start\nError: boom\n").unwrap();
        // The runner asks again only about the unfinished runs (seed 0 is done).
        let mut s = mk(&fake);
        assert_eq!(s.live_job("train-sac-s2").unwrap(), Some("3".into()));
        assert_eq!(
            s.train(&train(&out, 2), false).unwrap(),
            Outcome::Queued("3".into())
        );
        assert!(!s.ended_job("train-sac-s2"));
        assert_eq!(s.live_job("train-sac-s1").unwrap(), None);
        assert!(s.ended_job("train-sac-s1"));
        assert_eq!(
            s.train(&train(&out, 1), false).unwrap(),
            Outcome::Queued("6".into())
        );
        let fails = s.failures();
        assert_eq!(fails.len(), 1);
        assert_eq!(fails[0].0, "train-sac-s1");
        assert!(fails[0].1.contains("exit status 1") && fails[0].1.contains("Error: boom"));
        let e: Entry =
            serde_json::from_str(&std::fs::read_to_string(jobs.join("train-sac-s1.json")).unwrap())
                .unwrap();
        assert_eq!(
            (e.job_id.as_str(), e.attempt, e.budget),
            ("6", 2, Some(500))
        );
        // The old rc file went with the resubmission.
        assert!(!jobs.join("train-sac-s1.rc").exists());
        // The tables job (5) waits for a job that was replaced: a new one replaces it.
        s.finish(&["3".into(), "6".into()]).unwrap();
        {
            let f = fake.0.borrow();
            assert_eq!(f.cancelled, ["5"]);
            assert_eq!(f.submitted.len(), 7);
            assert_eq!(
                f.submitted[6],
                ("tables.sh".into(), vec!["3".into(), "6".into()])
            );
        }
        // A third call with nothing new keeps that tables job; a job whose dependency can
        // never be met is cancelled and resubmitted.
        fake.0.borrow_mut().queue.insert(
            "3".into(),
            Live {
                state: "PENDING".into(),
                reason: "DependencyNeverSatisfied".into(),
            },
        );
        let mut s = mk(&fake);
        assert_eq!(s.live_job("train-sac-s1").unwrap(), Some("6".into()));
        assert_eq!(s.live_job("train-sac-s2").unwrap(), None);
        assert_eq!(fake.0.borrow().cancelled, ["5", "3"]);
        s.finish(&["6".into()]).unwrap();
        assert_eq!(fake.0.borrow().submitted.len(), 7);
        let _ = std::fs::remove_dir_all(&out);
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
        s.eval(&eval(&out, 1), &["2".into()]).unwrap();
        {
            let mut f = fake.0.borrow_mut();
            f.queue.remove("1");
            f.queue.remove("3");
            f.queue.get_mut("2").unwrap().state = "RUNNING".into();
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
            line("sac-s1").contains("running (job 2, env step 340 of 500, checkpoint at 200)"),
            "{r}"
        );
        assert!(
            line("sac-s2").contains("failed: job 3 ended, exit status 101"),
            "{r}"
        );
        assert!(r.contains("thread 'main' panicked"), "{r}");
        assert!(
            line("sac-s1/complex").contains("pending (job 4, PENDING Dependency)"),
            "{r}"
        );
        assert!(r.contains("1 done, 1 failed, 1 pending, 1 running"), "{r}");
        // Nothing was written.
        assert_eq!(std::fs::read_dir(out.join("jobs")).unwrap().count(), before);
        let _ = std::fs::remove_dir_all(&out);
    }
}
