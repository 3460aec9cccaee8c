//! The suites: which rows each needs (through the runner), and their markdown and JSON
//! files. A suite some of whose runs or evaluations are still queued on the scheduler writes
//! nothing; the call that finds everything there writes it.

use std::path::PathBuf;

use super::runner::{RunRecord, Runner, Weights};
use super::{err, io, shell};
use crate::cli::CliError;
use crate::experiment::{
    self as ex, aggregate, AgentSpec, Learner, Perturbation, RobustRow, Row, Suite, PERTURBATIONS,
};
use crate::sim::BuiltinEnv;

fn rows_json(rows: &impl serde::Serialize) -> serde_json::Map<String, serde_json::Value> {
    let mut x = serde_json::Map::new();
    x.insert(
        "rows".into(),
        serde_json::to_value(rows).unwrap_or_default(),
    );
    x
}

pub fn dedup<T: Clone + PartialEq>(v: &[T]) -> Vec<T> {
    let mut out: Vec<T> = vec![];
    for x in v {
        if !out.contains(x) {
            out.push(x.clone());
        }
    }
    out
}

fn env_label(env: BuiltinEnv, pert: Option<&Perturbation>) -> String {
    let base = match env {
        BuiltinEnv::Complex => "complex (train)".to_string(),
        e => e.name().to_string(),
    };
    match pert {
        Some(p) => format!("{base}, {}", p.label),
        None => base,
    }
}

impl Runner<'_> {
    /// The row of trained agent `spec` on `env` (with `pert`); `None` if no seed finished
    /// or some seed is still queued (its evaluations are then submitted after it).
    pub fn trained_row(
        &mut self,
        spec: &'static AgentSpec,
        env: BuiltinEnv,
        pert: Option<&Perturbation>,
    ) -> Result<Option<Row>, CliError> {
        let (runs, queued) = self.runs_of(spec)?;
        let mut complete = queued.is_empty();
        let mut per_seed = vec![];
        let mut weights = vec![];
        for r in &runs {
            let (policy, w, subject) = self.weights_of(spec, r);
            let e = self.eval_request(&subject, &policy, env, pert);
            match self.ensure_eval(&e, Some(w.env_steps), &[])? {
                Some(eps) => per_seed.push(eps),
                None => complete = false,
            }
            weights.push(w);
        }
        // A queued run's final weights are known in advance; its best ones are not (they
        // are evaluated once it is done).
        if self.weights == Weights::Final || spec.base != Learner::Dreamer {
            for r in &queued {
                let dir = PathBuf::from(&r.dir);
                let e = self.eval_request(
                    &format!("{}-s{}", spec.name, r.seed),
                    &format!("checkpoint:{}", dir.display()),
                    env,
                    pert,
                );
                let after: Vec<String> = r.job.iter().cloned().collect();
                self.ensure_eval(&e, None, &after)?;
            }
        }
        if runs.is_empty() || !complete {
            return Ok(None);
        }
        let stats = aggregate(&per_seed).map_err(err)?;
        Ok(Some(Row {
            env: env_label(env, pert),
            agent: spec.name.into(),
            label: spec.label.into(),
            seeds: runs.iter().map(|r| r.seed).collect(),
            weights,
            stats,
        }))
    }

    /// The row of explorer `name`; `None` while its evaluation is queued.
    pub fn explorer_row(
        &mut self,
        name: &str,
        env: BuiltinEnv,
        pert: Option<&Perturbation>,
    ) -> Result<Option<Row>, CliError> {
        let e = self.eval_request(name, name, env, pert);
        let Some(eps) = self.ensure_eval(&e, None, &[])? else {
            return Ok(None);
        };
        Ok(Some(Row {
            env: env_label(env, pert),
            agent: name.into(),
            label: ex::explorer_label(name).unwrap_or(name).into(),
            seeds: vec![],
            weights: vec![],
            stats: aggregate(&[eps]).map_err(err)?,
        }))
    }

    /// The `vxs experiment` arguments that make these tables (without the executor's).
    pub fn experiment_argv(&self) -> Vec<String> {
        let a = self.a;
        let mut v: Vec<String> = vec![
            "experiment".into(),
            "--suite".into(),
            a.suite.join(","),
            "--budget".into(),
            a.budget.to_string(),
            "--seeds".into(),
            a.seeds.to_string(),
            "--out".into(),
            a.out.display().to_string(),
            "--preset".into(),
            a.preset.clone(),
            "--episodes".into(),
            a.episodes.to_string(),
            "--test-seed".into(),
            a.test_seed.to_string(),
            "--max-steps".into(),
            a.max_steps.to_string(),
            "--envs".into(),
            a.envs
                .iter()
                .map(|e| e.name())
                .collect::<Vec<_>>()
                .join(","),
            "--explorers".into(),
            if self.explorers.is_empty() {
                "none".into()
            } else {
                self.explorers.join(",")
            },
            "--weights".into(),
            a.weights.clone(),
        ];
        if let Some(l) = &a.agents {
            v.extend(["--agents".into(), l.join(",")]);
        }
        if let Some(c) = &a.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        if let Some(t) = a.target_return {
            v.extend(["--target-return".into(), t.to_string()]);
        }
        if a.force {
            v.push("--force".into());
        }
        v
    }

    /// The header every suite's markdown starts with.
    fn preamble(&self, title: &str) -> String {
        let a = self.a;
        format!(
            "# {title}\n\nProduced by `{}` at git revision {}{}. Trained on Complex for {} env steps \
             (preset `{}`{}), seeds {}; tested on {} episodes per env (seeds {}..{}, at most {} steps \
             each) with the {} weights. Cells: mean ± 95% CI (Student t) across the training seeds' \
             means when there are two or more seeds, else across the test episodes (the last \
             column says which); explorers: across episodes. Everything is also in the JSON file \
             next to this one.\n\n",
            shell(&self.experiment_argv()),
            self.git.0,
            match self.git.1 {
                Some(true) => " (with uncommitted changes)",
                _ => "",
            },
            a.budget,
            a.preset,
            a.config
                .as_ref()
                .map(|c| format!(", overlay `{}`", c.display()))
                .unwrap_or_default(),
            self.seeds()
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            a.episodes,
            a.test_seed,
            a.test_seed + a.episodes - 1,
            a.max_steps,
            a.weights,
        )
    }

    /// Common JSON fields plus the suite's own, written with its markdown.
    fn write(
        &mut self,
        suite: Suite,
        md: &str,
        mut extra: serde_json::Map<String, serde_json::Value>,
    ) -> Result<(), CliError> {
        let a = self.a;
        let runs: Vec<&RunRecord> = dedup(&self.used_runs)
            .iter()
            .filter_map(|k| self.runs.get(k))
            .collect();
        let evals: Vec<&super::runner::EvalRecord> = dedup(&self.used_evals)
            .iter()
            .filter_map(|k| self.evals.get(k).map(|e| &e.0))
            .collect();
        let mut j = serde_json::json!({
            "suite": suite.name(),
            "command": shell(&self.experiment_argv()),
            "git_revision": self.git.0,
            "git_dirty": self.git.1,
            "preset": a.preset,
            "config_overlay": a.config.as_ref().map(|c| c.display().to_string()),
            "budget": a.budget,
            "train_env": "complex",
            "seeds": self.seeds(),
            "episodes": a.episodes,
            "test_seeds": [a.test_seed, a.test_seed + a.episodes - 1],
            "max_steps": a.max_steps,
            "weights": a.weights,
            "ci": "95% Student t across the seeds' means with two or more seeds, else across test episodes (see each row's ci_over)",
            "runs": runs,
            "evaluations": evals,
        });
        if let Some(m) = j.as_object_mut() {
            m.append(&mut extra);
        }
        let base = a.out.join(suite.name());
        let mdp = base.with_extension("md");
        std::fs::write(&mdp, md).map_err(io(&mdp))?;
        let jp = base.with_extension("json");
        std::fs::write(&jp, serde_json::to_string_pretty(&j).unwrap_or_default())
            .map_err(io(&jp))?;
        println!("{md}\nwrote {} and {}\n", mdp.display(), jp.display());
        Ok(())
    }

    fn failed_note(&self, specs: &[&AgentSpec]) -> String {
        let mut s = String::new();
        for spec in specs {
            for seed in self.seeds() {
                if let Some(r) = self.runs.get(&(spec.name.to_string(), seed)) {
                    if let Some(e) = &r.error {
                        s += &format!(
                            "\n- {} seed {seed}: training failed ({e}); left out of the table.",
                            spec.label
                        );
                    }
                }
            }
        }
        if s.is_empty() {
            s
        } else {
            format!("\nFailed runs:{s}\n")
        }
    }

    /// Trains (or adopts, or submits) every run of `suite`; its agents.
    pub(super) fn train_suite(
        &mut self,
        suite: Suite,
    ) -> Result<Vec<&'static AgentSpec>, CliError> {
        self.suite_waiting.clear();
        let specs = self.suite_agents(suite);
        for s in &specs {
            self.runs_of(s)?;
        }
        Ok(specs)
    }

    /// Writes a suite's markdown (preamble, `intro`, `table`, failed runs) and JSON, unless
    /// it waits for scheduler jobs.
    pub(super) fn finish(
        &mut self,
        suite: Suite,
        title: &str,
        intro: &str,
        table: &str,
        specs: &[&AgentSpec],
        extra: serde_json::Map<String, serde_json::Value>,
    ) -> Result<(), CliError> {
        let waiting = dedup(&self.suite_waiting);
        let res = if waiting.is_empty() {
            let md = format!(
                "{}{intro}{table}{}",
                self.preamble(title),
                self.failed_note(specs)
            );
            self.write(suite, &md, extra)
        } else {
            // Live jobs by id; what this call is about to submit by task (`@<task>`).
            let (new, live): (Vec<&String>, Vec<&String>) =
                waiting.iter().partition(|w| w.starts_with('@'));
            let mut parts: Vec<String> = live.iter().map(|w| w.to_string()).collect();
            if !new.is_empty() {
                let tasks: Vec<&str> = new.iter().map(|w| &w[1..]).collect();
                parts.push(format!("to submit: {}", tasks.join(", ")));
            }
            println!(
                "{}: waiting for {} job(s) ({}); its tables are written when they are done\n",
                suite.name(),
                waiting.len(),
                parts.join("; ")
            );
            Ok(())
        };
        self.used_runs.clear();
        self.used_evals.clear();
        self.suite_waiting.clear();
        res
    }

    pub fn main_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Main)?;
        let mut rows = vec![];
        for env in self.a.envs.clone() {
            for s in &specs {
                rows.extend(self.trained_row(s, env, None)?);
            }
            for e in self.explorers.clone() {
                rows.extend(self.explorer_row(e, env, None)?);
            }
        }
        self.finish(
            Suite::Main,
            "Main comparison (paper Table II layout)",
            "",
            &ex::main_markdown(&rows),
            &specs,
            rows_json(&rows),
        )
    }

    pub fn ablation_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Ablation)?;
        let mut rows = vec![];
        for s in &specs {
            rows.extend(self.trained_row(s, BuiltinEnv::Complex, None)?);
        }
        self.finish(
            Suite::Ablation,
            "Ablations on Complex (paper Table III layout)",
            "",
            &ex::ablation_markdown(&rows),
            &specs,
            rows_json(&rows),
        )
    }

    pub fn robustness_suite(&mut self) -> Result<(), CliError> {
        let specs = self.train_suite(Suite::Robustness)?;
        let mut rows = vec![];
        let env = BuiltinEnv::Complex;
        let mut subjects: Vec<(Option<&'static AgentSpec>, &str)> =
            specs.iter().map(|s| (Some(*s), s.name)).collect();
        subjects.extend(self.explorers.clone().into_iter().map(|e| (None, e)));
        for (spec, name) in subjects {
            let clean: Option<Row> = match spec {
                Some(s) => self.trained_row(s, env, None)?,
                None => self.explorer_row(name, env, None)?,
            };
            for p in &PERTURBATIONS {
                let r = match spec {
                    Some(s) => self.trained_row(s, env, Some(p))?,
                    None => self.explorer_row(name, env, Some(p))?,
                };
                if let (Some(clean), Some(r)) = (&clean, r) {
                    rows.push(RobustRow::new(name, &r.label, p, &clean.stats, r.stats));
                }
            }
        }
        let mut x = rows_json(&rows);
        x.insert(
            "perturbations".into(),
            serde_json::to_value(PERTURBATIONS).unwrap_or_default(),
        );
        self.finish(
            Suite::Robustness,
            "Robustness on Complex",
            "Drop = clean return - perturbed return (means), on the same test seeds; Drop % = \
             Drop / |clean return|. Caveat: the scan at reset is not rewarded (the reward at \
             reset is 0 by definition), so a perturbation that makes it reveal less (occlusion) \
             leaves cells that later steps are rewarded for: its return can rise for every \
             policy. Compare the coverage columns.\n\n",
            &ex::robustness_markdown(&rows),
            &specs,
            x,
        )
    }
}
