//! Where the runner's requests run: in this process ([`super::local::Local`], the default)
//! or as jobs of a Slurm cluster ([`super::slurm::Slurm`]). Both write the same files into
//! the same layout, so a suite started on one executor can be finished on the other.

use super::requests::{EvalRequest, TrainRequest};
use crate::cli::CliError;

/// What an executor did with a request.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It ran here, with its error if it failed.
    Done(Result<(), String>),
    /// A scheduler job (its id, or `@<task>` until [`Executor::finish`] submits it) will
    /// run it; the result is not there yet.
    Queued(String),
}

/// Runs or submits the runner's requests.
pub trait Executor {
    /// Trains `t` (resuming its checkpoint when `resume`), or queues it for submission.
    fn train(&mut self, t: &TrainRequest, resume: bool) -> Result<Outcome, CliError>;
    /// Evaluates `e`, or queues it for submission to start after the jobs `after` succeed.
    fn eval(&mut self, e: &EvalRequest, after: &[String]) -> Result<Outcome, CliError>;
    /// The id of a live scheduler job working on `task` (`train-...`, `eval-...`), if any.
    fn live_job(&mut self, task: &str) -> Result<Option<String>, CliError>;
    /// True when the previous attempt at `task` was a job of this executor that has ended
    /// (a fresh log is then not another process still training).
    fn ended_job(&mut self, task: &str) -> bool;
    /// Called once every suite was visited: submits what was queued (as job arrays).
    /// `waiting` holds the jobs the tables wait for (empty: everything is there and the
    /// tables were written).
    fn finish(&mut self, waiting: &[String]) -> Result<(), CliError>;
    /// Failures of earlier jobs found on the way (name, reason with the log's tail).
    fn failures(&self) -> Vec<(String, String)> {
        vec![]
    }
}
