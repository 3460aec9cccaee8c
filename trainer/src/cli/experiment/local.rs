//! The local executor: each request in this process, one after the other.

use std::path::{Path, PathBuf};

use super::executor::{Executor, Outcome};
use super::requests::{EvalRequest, TrainRequest};
use super::{err, io, shell};
use crate::cli::CliError;

/// Holds `DIR/runs/<name>.lock` while a run trains in this process.
struct Lock(PathBuf);

impl Lock {
    fn take(path: PathBuf) -> Result<Self, CliError> {
        if let Ok(text) = std::fs::read_to_string(&path) {
            let pid = text.trim();
            let alive = !pid.is_empty() && Path::new("/proc").join(pid).exists();
            if alive && pid != std::process::id().to_string() {
                return Err(err(format!(
                    "{} is held by process {pid} (another `vxs experiment` training this run); \
                     wait for it or remove the file if that process is gone",
                    path.display()
                )));
            }
        }
        std::fs::write(&path, std::process::id().to_string()).map_err(io(&path))?;
        Ok(Self(path))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Trains and evaluates in this process, one request after the other. It still asks the
/// scheduler (when `squeue` exists) whether a job of an earlier `--executor slurm` call is
/// working on a request, and then refuses to run it twice.
pub struct Local {
    jobs: Option<super::slurm::Jobs>,
}

impl Local {
    /// The local executor of the suite in `out`.
    pub fn new(out: &Path) -> Self {
        let jobs = out
            .join("jobs")
            .is_dir()
            .then(|| super::slurm::Jobs::open(out, Box::new(super::slurm::Sbatch)))
            .and_then(|j| j.ok());
        Self { jobs }
    }
}

impl Executor for Local {
    fn train(&mut self, t: &TrainRequest, resume: bool) -> Result<Outcome, CliError> {
        let runs = t.dir.parent().unwrap_or(Path::new(".")).to_path_buf();
        std::fs::create_dir_all(&runs).map_err(io(&runs))?;
        let _lock = Lock::take(runs.join(format!("{}.lock", t.name())))?;
        let targs = t.args(resume);
        let mut argv = t.argv();
        if resume {
            argv.push("--resume".into());
        }
        println!("{}: {}", t.name(), shell(&argv));
        let res = crate::cli::train::run(&targs);
        if crate::interrupt::requested() {
            return Err(err(format!(
                "interrupted while training {} (checkpoint written); run the same command again \
                 to continue",
                t.name()
            )));
        }
        Ok(Outcome::Done(res.map_err(|e| e.to_string())))
    }

    fn eval(&mut self, e: &EvalRequest, _after: &[String]) -> Result<Outcome, CliError> {
        println!("{}", e.command());
        e.run_staged()?;
        Ok(Outcome::Done(Ok(())))
    }

    fn live_job(&mut self, task: &str) -> Result<Option<String>, CliError> {
        let Some(j) = &mut self.jobs else {
            return Ok(None);
        };
        match j.live(task) {
            Ok(Some(id)) => Err(err(format!(
                "{task}: Slurm job {id} of an earlier `--executor slurm` call is on it; wait for \
                 it (`vxs experiment --status DIR`) or cancel it (`scancel {id}`)"
            ))),
            Ok(None) => Ok(None),
            // No scheduler reachable: no job can be running.
            Err(_) => Ok(None),
        }
    }

    fn ended_job(&mut self, task: &str) -> bool {
        match &mut self.jobs {
            Some(j) => j.entry(task).is_some() && matches!(j.live(task), Ok(None)),
            None => false,
        }
    }

    fn finish(&mut self, _waiting: &[String]) -> Result<(), CliError> {
        Ok(())
    }
}
