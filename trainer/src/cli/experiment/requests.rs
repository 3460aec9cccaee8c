//! The typed requests of the runner: one training run and one evaluation. Each knows its
//! directory, its task name (`train-<agent>-s<seed>`, `eval-<subject>-<leaf>`: the name of
//! its scheduler job and of its files under `DIR/jobs/`) and its `vxs` command line, the
//! reproducible command recorded beside the result and run by a cluster job.
//!
//! In-process, a request builds its `train::TrainArgs` / `eval::EvalArgs` directly; the
//! command line is written from the same fields, and a test parses every request's command
//! back and checks it gives the same arguments.

use std::path::PathBuf;

use super::{err, io, shell};
use crate::cli::eval::EvalArgs;
use crate::cli::train::TrainArgs;
use crate::cli::{CliError, EnvArgs, HygieneArgs, PoolArgs};
use crate::experiment::{AgentSpec, Perturbation};
use crate::sim::BuiltinEnv;

/// One training run: agent `spec`, seed `seed`, to `budget` env steps on `env`.
#[derive(Clone, Debug)]
pub struct TrainRequest {
    /// The agent.
    pub spec: &'static AgentSpec,
    /// The training map.
    pub env: BuiltinEnv,
    /// Training seed.
    pub seed: u64,
    /// Env steps to train for.
    pub budget: u64,
    /// DREAMer-VXS preset.
    pub preset: String,
    /// TOML overlay.
    pub config: Option<PathBuf>,
    /// The run directory, `DIR/runs/<agent>-s<seed>`.
    pub dir: PathBuf,
}

impl TrainRequest {
    /// `<agent>-s<seed>`.
    pub fn name(&self) -> String {
        format!("{}-s{}", self.spec.name, self.seed)
    }

    /// Name of its job and files under `DIR/jobs/`.
    pub fn task(&self) -> String {
        format!("train-{}", self.name())
    }

    /// The `vxs train` arguments (without `--resume`).
    pub fn argv(&self) -> Vec<String> {
        let mut v: Vec<String> = vec![
            "train".into(),
            "--agent".into(),
            self.spec.base.name().into(),
            "--env".into(),
            self.env.name().into(),
            "--preset".into(),
            self.preset.clone(),
            "--seed".into(),
            self.seed.to_string(),
            "--steps".into(),
            self.budget.to_string(),
            "--out".into(),
            self.dir.display().to_string(),
        ];
        if let Some(c) = &self.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        v.extend(self.spec.ablation.flags());
        v
    }

    /// The command line, shell-quoted.
    pub fn command(&self) -> String {
        shell(&self.argv())
    }

    /// The `vxs train` arguments, with `--resume` when `resume`.
    pub fn args(&self, resume: bool) -> TrainArgs {
        TrainArgs {
            agent: self.spec.base,
            env: EnvArgs::builtin(self.env, crate::sim::env::MAX_STEPS),
            pool: PoolArgs::default(),
            preset: self.preset.clone(),
            config: self.config.clone(),
            seed: self.seed,
            out: self.dir.clone(),
            steps: Some(self.budget as usize),
            resume,
            ablation: self.spec.ablation,
            replay_capacity: None,
        }
    }
}

/// One evaluation: `policy` on `env` (with `pert`), into `DIR/eval/<subject>/<leaf>`.
#[derive(Clone, Debug)]
pub struct EvalRequest {
    /// `<agent>-s<seed>[-best]` or an explorer's name.
    pub subject: String,
    /// `vxs eval --policy` value.
    pub policy: String,
    /// Test environment.
    pub env: BuiltinEnv,
    /// Perturbation, if any.
    pub pert: Option<Perturbation>,
    /// Test episodes.
    pub episodes: u64,
    /// First test seed.
    pub seed: u64,
    /// Episode length limit.
    pub max_steps: usize,
    /// The evaluation directory.
    pub dir: PathBuf,
}

impl EvalRequest {
    /// `<env>[-<perturbation>]`.
    pub fn leaf(env: BuiltinEnv, pert: Option<&Perturbation>) -> String {
        match pert {
            Some(p) => format!("{}-{}", env.name(), p.name),
            None => env.name().to_string(),
        }
    }

    /// Name of its job and files under `DIR/jobs/`.
    pub fn task(&self) -> String {
        format!(
            "eval-{}-{}",
            self.subject,
            Self::leaf(self.env, self.pert.as_ref())
        )
    }

    /// The `vxs eval` arguments.
    pub fn argv(&self) -> Vec<String> {
        self.argv_into(&self.dir)
    }

    /// Where the evaluation is written before its files move into [`Self::dir`]
    /// (`metrics.json` last): `<subject>/.<leaf>.partial` beside it, so an interrupted one
    /// leaves nothing that looks finished.
    pub fn stage(&self) -> PathBuf {
        let leaf = Self::leaf(self.env, self.pert.as_ref());
        self.dir
            .parent()
            .map(|p| p.join(format!(".{leaf}.partial")))
            .unwrap_or_else(|| PathBuf::from(format!(".{leaf}.partial")))
    }

    /// The `vxs eval` arguments with `--out out`.
    pub fn argv_into(&self, out: &std::path::Path) -> Vec<String> {
        let mut argv: Vec<String> = vec![
            "eval".into(),
            "--env".into(),
            self.env.name().into(),
            "--policy".into(),
            self.policy.clone(),
            "--episodes".into(),
            self.episodes.to_string(),
            "--seed".into(),
            self.seed.to_string(),
            "--max-steps".into(),
            self.max_steps.to_string(),
        ];
        if let Some(p) = &self.pert {
            for (flag, v) in [
                ("--sensor-noise", p.sensor_noise),
                ("--actuator-noise", p.actuator_noise),
                ("--occlusion", p.occlusion),
                ("--odom-drift", p.odom_drift),
            ] {
                if v != 0.0 {
                    argv.extend([flag.to_string(), v.to_string()]);
                }
            }
        }
        argv.extend(["--out".into(), out.display().to_string()]);
        argv
    }

    /// The command line, shell-quoted.
    pub fn command(&self) -> String {
        shell(&self.argv())
    }

    /// The `vxs eval` arguments.
    pub fn args(&self) -> EvalArgs {
        self.args_into(&self.dir)
    }

    /// The `vxs eval` arguments with `--out out`.
    pub fn args_into(&self, out: &std::path::Path) -> EvalArgs {
        let mut env = EnvArgs::builtin(self.env, self.max_steps);
        if let Some(p) = &self.pert {
            env.sensor_noise = p.sensor_noise;
            env.actuator_noise = p.actuator_noise;
            env.occlusion = p.occlusion;
            env.odom_drift = p.odom_drift;
        }
        EvalArgs {
            env,
            pool: PoolArgs::default(),
            policy: self.policy.clone(),
            episodes: self.episodes,
            seed: self.seed,
            out: Some(out.to_path_buf()),
            suite: None,
            hygiene: HygieneArgs::default(),
        }
    }

    /// Evaluates into [`Self::stage`] and moves the files into [`Self::dir`], `metrics.json`
    /// last (what the local executor runs; the Slurm job's script does the same in bash).
    pub fn run_staged(&self) -> Result<(), CliError> {
        let stage = self.stage();
        if stage.exists() {
            std::fs::remove_dir_all(&stage).map_err(io(&stage))?;
        }
        let res = crate::cli::eval::run(&self.args_into(&stage))
            .and_then(|()| publish(&stage, &self.dir));
        let _ = std::fs::remove_dir_all(&stage);
        res
    }
}

/// Moves the files of `stage` into `dir`, `metrics.json` last (a rename within one file
/// system: it appears whole or not at all).
fn publish(stage: &std::path::Path, dir: &std::path::Path) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut names: Vec<std::ffi::OsString> = std::fs::read_dir(stage)
        .map_err(io(stage))?
        .filter_map(|e| e.ok().map(|e| e.file_name()))
        .collect();
    if !names.iter().any(|n| n == "metrics.json") {
        return Err(err(format!(
            "{}: the evaluation wrote no metrics.json",
            stage.display()
        )));
    }
    names.sort_by_key(|n| n == "metrics.json");
    for n in names {
        let (from, to) = (stage.join(&n), dir.join(&n));
        std::fs::rename(&from, &to).map_err(io(&from))?;
    }
    Ok(())
}
