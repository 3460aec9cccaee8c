//! Calibration data: scan sequences the float model and the exported file are both run on.
//!
//! Fresh simulator rollouts (a behaviour policy drives the robot; the two models only
//! observe), the checkpoint's replay buffer (its longest episodes), or the LaserScans of a
//! recorded ROS 2 bag (MCAP), so the file is checked on the user's own sensor.

use crate::error::ExportError;
use std::path::Path;
use vxs_trainer::checkpoint::Checkpoint;
use vxs_trainer::episode::{EnvSpec, EpisodeError};
use vxs_trainer::policy::PolicyContext;
use vxs_trainer::sim::BuiltinEnv;
use vxs_trainer::trained::policy_from_spec;

/// One sequence: scans in metres, the first one right after an episode reset.
pub type Sequence = Vec<Vec<f32>>;

/// Where the calibration scans come from.
#[derive(Clone, Debug)]
pub struct RolloutSpec {
    /// The world.
    pub env: BuiltinEnv,
    /// The behaviour policy (`vxs eval --policy` syntax: `random`, `wall`, `frontier`,
    /// `checkpoint:DIR`, ...).
    pub drive: String,
    /// Number of sequences.
    pub sequences: usize,
    /// Steps per sequence (shorter when the episode ends in a collision).
    pub steps: usize,
    /// Seed of the first episode; sequence `i` uses `seed + i`.
    pub seed: u64,
}

/// Runs the behaviour policy and records what the LiDAR saw.
pub fn rollouts(spec: &RolloutSpec) -> Result<Vec<Sequence>, ExportError> {
    let mut env = EnvSpec::builtin(spec.env, spec.steps.max(1)).build()?;
    let mut policy = policy_from_spec(&spec.drive)?;
    let mut out = Vec::with_capacity(spec.sequences);
    for i in 0..spec.sequences {
        let seed = spec.seed.wrapping_add(i as u64);
        let mut obs = env.reset(seed).map_err(EpisodeError::from)?;
        policy.reset(seed);
        let mut seq = Vec::with_capacity(spec.steps);
        while seq.len() < spec.steps {
            seq.push(obs.to_vec());
            let a = policy.act(&obs, &PolicyContext::from_env(&env))?;
            let s = env.step(a).map_err(EpisodeError::from)?;
            if s.terminated || s.truncated {
                break;
            }
            obs = s.obs;
        }
        out.push(seq);
    }
    Ok(out)
}

/// Up to `n` of the longest episodes in the checkpoint's replay buffer, each cut to at most
/// `steps` scans. Errors when the checkpoint saved no buffer.
pub fn from_replay(dir: &Path, n: usize, steps: usize) -> Result<Vec<Sequence>, ExportError> {
    let ck = Checkpoint::load(dir, &candle_core::Device::Cpu)?;
    let replay = ck.replay.ok_or_else(|| {
        ExportError::Usage(format!(
            "{}: the checkpoint has no replay buffer; use --calibration-source sim",
            dir.display()
        ))
    })?;
    let mut eps: Vec<_> = replay.iter().collect();
    eps.sort_by_key(|e| std::cmp::Reverse(e.steps()));
    Ok(eps
        .into_iter()
        .take(n)
        .map(|e| {
            (0..e.steps().min(steps))
                .map(|k| e.scan_mm(k).iter().map(|&mm| mm as f32 / 1000.0).collect())
                .collect()
        })
        .collect())
}

/// Up to `n` sequences of `steps` consecutive LaserScans from the ROS 2 bag (MCAP) at
/// `path`, topic `topic`, each resampled into `beams` one-bin-per-`360 / beams`-degree
/// ranges as the runtime's `LaserScan::resample` does on the robot (a bin no valid beam
/// falls in reads `+inf`, no return). Scans that do not decode or resample are skipped.
/// Errors when the bag cannot be read or holds no usable scan on `topic`.
pub fn from_mcap(
    path: &Path,
    topic: &str,
    beams: usize,
    n: usize,
    steps: usize,
) -> Result<Vec<Sequence>, ExportError> {
    // Odometry is not needed: the check feeds map models a synthetic drive.
    let bag = vxs_trainer::bag::read_bag(path, topic, "")
        .map_err(|e| ExportError::Usage(e.to_string()))?;
    let mut scans: Vec<Vec<f32>> = Vec::with_capacity(bag.scans.len());
    for s in &bag.scans {
        let Ok(view) = vxs_ros::convert::laser_scan(&s.msg, 0.0) else {
            continue;
        };
        let mut bins = vec![0.0f32; beams.max(1)];
        if view.resample(&mut bins).is_ok() {
            scans.push(bins);
        }
    }
    if scans.is_empty() {
        return Err(ExportError::Usage(format!(
            "{}: no usable LaserScan on {topic} for calibration",
            path.display()
        )));
    }
    Ok(scans
        .chunks(steps.max(1))
        .take(n)
        .map(|c| c.to_vec())
        .collect())
}
