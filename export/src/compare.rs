//! `vxs-export compare`: closed-loop float vs exported files on the same seeds.
//!
//! Each variant drives the simulator itself (the float policy in candle, or a model file
//! through `RuntimePolicy`, the `vxs eval --policy runtime:FILE` path). For a file, a shadow
//! float policy sees the same scans (with its own recurrent state fed by its own actions) and
//! the step counts as "differs" when either command differs by more than 5 % of its range.

use crate::convert::{read_checkpoint, writer, HeadSet};
use crate::error::ExportError;
use crate::plan::{precision_name, PrecisionPlan};
use crate::verify::differs_5pct;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use vxs_runtime::Precision;
use vxs_trainer::checkpoint::checkpoint_dir;
use vxs_trainer::episode::{EnvSpec, EpisodeError};
use vxs_trainer::metrics::{mean_ci95, EpisodeRecorder, Summary};
use vxs_trainer::policy::{Policy as _, RuntimePolicy};
use vxs_trainer::sim::BuiltinEnv;
use vxs_trainer::trained::LearnedPolicy;

/// What to compare.
#[derive(Clone, Debug)]
pub struct CompareSpec {
    /// The world.
    pub env: BuiltinEnv,
    /// Episodes per variant; episode `i` uses seed `seed + i`.
    pub episodes: usize,
    /// First seed.
    pub seed: u64,
    /// Episode length limit.
    pub max_steps: usize,
    /// File precisions to compare with the float policy (each with the default plan).
    pub precisions: Vec<Precision>,
}

/// One variant's results.
#[derive(Clone, Debug, Serialize)]
pub struct CompareRow {
    /// `float`, `f32-file`, `int8-file`, `int4-file`.
    pub name: String,
    /// Model file size in bytes (0 for the float policy).
    pub file_bytes: usize,
    /// Episode metrics with means and 95 % CIs.
    pub summary: Summary,
    /// Per episode: fraction of steps whose action differs from the shadow float policy's
    /// by more than 5 % of the range (0 for the float policy).
    pub differs: Vec<f64>,
}

/// Runs every variant on `spec.episodes` seeds.
pub fn compare(dir: &Path, spec: &CompareSpec) -> Result<Vec<CompareRow>, ExportError> {
    let cdir = checkpoint_dir(dir);
    if !cdir.join("checkpoint.json").is_file() {
        return Err(ExportError::MissingCheckpoint(dir.to_path_buf()));
    }
    let mut env = EnvSpec::builtin(spec.env, spec.max_steps).build()?;
    let src = read_checkpoint(&cdir, HeadSet::Policy)?;
    let mut rows = Vec::new();
    let mut float = LearnedPolicy::load(&cdir)?;
    rows.push(run_variant(
        &mut env,
        spec,
        "float".into(),
        0,
        None,
        &mut float,
    )?);
    for &p in &spec.precisions {
        let bytes = writer(&src, &PrecisionPlan::with_defaults(p))?.to_bytes()?;
        let n = bytes.len();
        let name = format!("{}-file", precision_name(p));
        let rt =
            RuntimePolicy::from_bytes(bytes, name.clone()).map_err(|err| ExportError::Model {
                what: name.clone(),
                err,
            })?;
        rows.push(run_variant(&mut env, spec, name, n, Some(rt), &mut float)?);
    }
    Ok(rows)
}

fn run_variant(
    env: &mut vxs_trainer::sim::Env,
    spec: &CompareSpec,
    name: String,
    file_bytes: usize,
    mut file: Option<RuntimePolicy>,
    float: &mut LearnedPolicy,
) -> Result<CompareRow, ExportError> {
    let mut episodes = Vec::new();
    let mut differs = Vec::new();
    for i in 0..spec.episodes {
        let seed = spec.seed.wrapping_add(i as u64);
        let mut obs = env.reset(seed).map_err(EpisodeError::from)?;
        float.reset(seed);
        if let Some(f) = file.as_mut() {
            f.reset(seed);
        }
        let mut rec = EpisodeRecorder::default();
        rec.start(env);
        let (mut steps, mut diff) = (0usize, 0usize);
        loop {
            let odom = env.info().odom;
            let want = float.step_trace(&obs[..], Some(&odom))?;
            let fa = [want.action[0], want.action[1]];
            let cmd = match file.as_mut() {
                Some(f) => {
                    let a = f.step_scan(&obs[..], Some(&odom))?;
                    diff += usize::from(differs_5pct(a.normalized, fa));
                    [a.v, a.w]
                }
                None => vxs_trainer::policy::learned::command(&fa, float.arch()),
            };
            let s = env.step(cmd).map_err(EpisodeError::from)?;
            rec.record(&s);
            steps += 1;
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        episodes.push(rec.metrics());
        differs.push(diff as f64 / steps.max(1) as f64);
    }
    Ok(CompareRow {
        name,
        file_bytes,
        summary: Summary::new(episodes),
        differs,
    })
}

fn pm(m: f64, c: f64) -> String {
    if c.is_nan() {
        format!("{m:.3}")
    } else {
        format!("{m:.3} ± {c:.3}")
    }
}

/// The comparison as a markdown table; the last column says, per metric (return, coverage,
/// collision rate), whether the variant's mean lies inside the float policy's 95 % CI.
pub fn table(title: &str, rows: &[CompareRow]) -> String {
    let mut s = format!(
        "{title}\n| policy | file bytes | return | coverage | collision rate | steps with action diff > 5 % | inside float 95 % CI (return / coverage / collision) |\n|---|---|---|---|---|---|---|\n"
    );
    let Some(f) = rows.first() else {
        return s;
    };
    let metric = |r: &CompareRow| {
        [
            (r.summary.mean.ret, r.summary.ci95.ret),
            (r.summary.mean.coverage, r.summary.ci95.coverage),
            (r.summary.mean.collision, r.summary.ci95.collision),
        ]
    };
    let fm = metric(f);
    for r in rows {
        let m = metric(r);
        let (dm, dc) = mean_ci95(&r.differs);
        let inside: Vec<&str> = m
            .iter()
            .zip(&fm)
            .map(|(&(v, _), &(fv, fc))| {
                if fc.is_nan() {
                    "n/a"
                } else if (v - fv).abs() <= fc + 1e-12 {
                    "yes"
                } else {
                    "NO"
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.file_bytes,
            pm(m[0].0, m[0].1),
            pm(m[1].0, m[1].1),
            pm(m[2].0, m[2].1),
            pm(dm, dc),
            if r.name == "float" {
                "-".to_string()
            } else {
                inside.join(" / ")
            }
        );
    }
    s
}
