//! The typed requests of the runner: one training run and one evaluation. Each knows its
//! directory, its task name (`train-<agent>-s<seed>`, `eval-<subject>-<leaf>`: the name of
//! its scheduler job and of its files under `DIR/jobs/`) and its `vxs` command line, the
//! reproducible command recorded beside the result and run by a cluster job.
//!
//! In-process, a request becomes `train::TrainArgs` / `eval::EvalArgs` through the same
//! clap parser the command line uses, so the in-process run and the recorded command can
//! never disagree.

use std::path::PathBuf;

use clap::Parser;

use super::{err, io, shell};
use crate::cli::{CliError, Command};
use crate::experiment::{AgentSpec, Perturbation};
use crate::sim::BuiltinEnv;

/// One training run: agent `spec`, seed `seed`, to `budget` env steps on Complex.
#[derive(Clone, Debug)]
pub struct TrainRequest {
    /// The agent.
    pub spec: &'static AgentSpec,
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
        let mut v: Vec<String> = [
            "train",
            "--agent",
            self.spec.base,
            "--env",
            "complex",
            "--preset",
            &self.preset,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        v.extend([
            "--seed".into(),
            self.seed.to_string(),
            "--steps".into(),
            self.budget.to_string(),
            "--out".into(),
            self.dir.display().to_string(),
        ]);
        if let Some(c) = &self.config {
            v.extend(["--config".into(), c.display().to_string()]);
        }
        v.extend(self.spec.flags.iter().map(|s| s.to_string()));
        v
    }

    /// The command line, shell-quoted.
    pub fn command(&self) -> String {
        shell(&self.argv())
    }

    /// The parsed `vxs train` arguments, with `--resume` when `resume`.
    pub fn args(&self, resume: bool) -> Result<crate::cli::train::TrainArgs, CliError> {
        let mut argv = self.argv();
        if resume {
            argv.push("--resume".into());
        }
        match parse_command(&argv)? {
            Command::Train(t) => Ok(t),
            _ => Err(err("internal: not a train command")),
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

    /// The parsed `vxs eval` arguments.
    pub fn args(&self) -> Result<crate::cli::eval::EvalArgs, CliError> {
        self.args_into(&self.dir)
    }

    /// The parsed `vxs eval` arguments with `--out out`.
    pub fn args_into(&self, out: &std::path::Path) -> Result<crate::cli::eval::EvalArgs, CliError> {
        match parse_command(&self.argv_into(out))? {
            Command::Eval(e) => Ok(e),
            _ => Err(err("internal: not an eval command")),
        }
    }

    /// Evaluates into [`Self::stage`] and moves the files into [`Self::dir`], `metrics.json`
    /// last (what the local executor runs; the Slurm job's script does the same in bash).
    pub fn run_staged(&self) -> Result<(), CliError> {
        let stage = self.stage();
        if stage.exists() {
            std::fs::remove_dir_all(&stage).map_err(io(&stage))?;
        }
        let res = crate::cli::eval::run(&self.args_into(&stage)?)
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

fn parse_command(argv: &[String]) -> Result<Command, CliError> {
    crate::cli::Cli::try_parse_from(std::iter::once("vxs".to_string()).chain(argv.iter().cloned()))
        .map(|c| c.command)
        .map_err(|e| err(format!("internal command line `{}`: {e}", shell(argv))))
}
