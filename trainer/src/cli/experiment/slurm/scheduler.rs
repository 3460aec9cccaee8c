//! The Slurm commands (sbatch, squeue, sacct, scancel) behind a trait, their output read,
//! and the `--array` value sbatch takes.

use std::collections::BTreeMap;
use std::path::Path;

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

pub(super) fn command_out(cmd: &str, args: &[String]) -> Result<String, String> {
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
