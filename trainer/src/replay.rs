//! Replay buffer of whole episodes.
//!
//! Scans are stored as u16 millimetres (720 bytes per 360-beam scan, so the paper's 1M
//! transitions take about 0.75 GB); actions are stored normalised to `[-1, 1]^2`. The
//! capacity counts transitions and the oldest whole episodes are evicted. Sampling draws a
//! uniformly random step and reads `T` consecutive steps, running on into the next stored
//! episode (marked `is_first`) when an episode ends, so short episodes are used too.

use crate::rng::Rng;
use crate::wm::{preprocess_range, Batch};
use candle_core::{Device, Tensor};
use rand::Rng as _;
use std::collections::VecDeque;

/// Why the replay buffer cannot do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Reading or writing a replay file failed.
    #[error("replay file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A replay file is not in the expected format.
    #[error("replay file {path} is corrupt: {why}")]
    Corrupt {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// Sampling from an empty buffer.
    #[error("replay buffer is empty")]
    Empty,
    /// An episode does not match the buffer (beam count, lengths, capacity).
    #[error("bad episode: {0}")]
    BadEpisode(String),
    /// Building the batch tensors failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// Range in metres -> stored millimetres (NaN, -inf -> 0; +inf and beyond 65.5 m -> 65535).
pub fn range_to_mm(r: f32) -> u16 {
    if r.is_nan() {
        0
    } else {
        (r * 1000.0).round().clamp(0.0, u16::MAX as f32) as u16
    }
}

/// A feature in `[0, 1]` -> stored 1/65535ths (NaN -> 0).
pub fn feature_to_q(f: f32) -> u16 {
    if f.is_nan() {
        0
    } else {
        (f.clamp(0.0, 1.0) * 65535.0).round() as u16
    }
}

/// One episode: `n` observations and the `n - 1` transitions between them. An observation is
/// a scan plus, for policies that read the robot's map, `features` values in `[0, 1]` per
/// step (`Env::features`), stored as 1/65535ths.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    beams: usize,
    scans_mm: Vec<u16>,
    features: usize,
    features_q: Vec<u16>,
    /// `prev_action[k]`: the action taken before observation `k` (zero at `k = 0`).
    prev_action: Vec<[f32; 2]>,
    /// `reward[k]`: the reward received on arriving at observation `k` (zero at `k = 0`).
    reward: Vec<f32>,
    terminated: bool,
}

impl Episode {
    /// Starts an episode with the scan returned by `reset` (ranges in metres).
    pub fn new(first_scan: &[f32]) -> Self {
        Self::with_features(first_scan, &[])
    }

    /// Starts an episode at an env's current observation (with its map features, if any).
    pub fn from_env(env: &crate::sim::Env) -> Self {
        Self::with_features(env.obs(), env.features())
    }

    /// Starts an episode whose observations carry `first_features.len()` features per step.
    pub fn with_features(first_scan: &[f32], first_features: &[f32]) -> Self {
        Self {
            beams: first_scan.len(),
            scans_mm: first_scan.iter().map(|&r| range_to_mm(r)).collect(),
            features: first_features.len(),
            features_q: first_features.iter().map(|&f| feature_to_q(f)).collect(),
            prev_action: vec![[0.0; 2]],
            reward: vec![0.0],
            terminated: false,
        }
    }

    /// Appends one transition: the normalised action taken, the reward, the next scan.
    pub fn push(&mut self, action: [f32; 2], reward: f32, scan: &[f32]) -> Result<(), ReplayError> {
        self.push_with(action, reward, scan, &[])
    }

    /// [`Episode::push`] with the next observation's features.
    pub fn push_with(
        &mut self,
        action: [f32; 2],
        reward: f32,
        scan: &[f32],
        features: &[f32],
    ) -> Result<(), ReplayError> {
        if features.len() != self.features {
            return Err(ReplayError::BadEpisode(format!(
                "{} features, expected {}",
                features.len(),
                self.features
            )));
        }
        if scan.len() != self.beams {
            return Err(ReplayError::BadEpisode(format!(
                "scan of {} beams, expected {}",
                scan.len(),
                self.beams
            )));
        }
        if !reward.is_finite() || action.iter().any(|a| !a.is_finite()) {
            return Err(ReplayError::BadEpisode(
                "non-finite reward or action".into(),
            ));
        }
        self.scans_mm.extend(scan.iter().map(|&r| range_to_mm(r)));
        self.features_q
            .extend(features.iter().map(|&f| feature_to_q(f)));
        self.prev_action.push(action);
        self.reward.push(reward);
        Ok(())
    }

    /// Marks the episode as ended by termination (collision): its last step does not continue.
    pub fn set_terminated(&mut self, terminated: bool) {
        self.terminated = terminated;
    }

    /// Whether the episode ended by termination.
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// Number of observations.
    pub fn steps(&self) -> usize {
        self.reward.len()
    }

    /// Number of transitions.
    pub fn transitions(&self) -> usize {
        self.steps() - 1
    }

    /// Beams per scan.
    pub fn beams(&self) -> usize {
        self.beams
    }

    /// Features per observation (0 for scan-only episodes).
    pub fn features(&self) -> usize {
        self.features
    }

    /// The stored features of observation `k` in 1/65535ths.
    pub fn features_q(&self, k: usize) -> &[u16] {
        &self.features_q[k * self.features..(k + 1) * self.features]
    }

    /// The stored scan `k` in millimetres.
    pub fn scan_mm(&self, k: usize) -> &[u16] {
        &self.scans_mm[k * self.beams..(k + 1) * self.beams]
    }

    /// Sum of the rewards.
    pub fn total_reward(&self) -> f64 {
        self.reward.iter().map(|&r| r as f64).sum()
    }
}

/// Where one row of [`Replay::sample_streams`] reads next: an episode by the number of
/// episodes added before it, and a step in it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct StreamPos {
    episode: u64,
    step: usize,
}

/// A fixed number of sequence streams over a replay buffer (`train.carry_state`): each
/// batch row walks on through its episode chunk by chunk, so the model trains on the
/// recurrent state it has after many steps, as on the robot, instead of restarting it
/// every `seq_len` steps.
#[derive(Clone, Debug)]
pub struct Streams {
    rows: usize,
    next: Vec<Option<StreamPos>>,
}

impl Streams {
    /// `rows` new streams (each starts at a random episode's first step).
    pub fn new(rows: usize) -> Self {
        Self { rows, next: vec![] }
    }

    /// Number of streams (rows of every batch).
    pub fn rows(&self) -> usize {
        self.rows
    }
}

/// A replay buffer of whole episodes with a capacity in transitions.
#[derive(Clone, Debug)]
pub struct Replay {
    beams: usize,
    features: usize,
    capacity: usize,
    episodes: VecDeque<Episode>,
    /// Global index of each episode's first step.
    starts: Vec<usize>,
    transitions: usize,
    steps: usize,
    added: u64,
}

impl Replay {
    /// An empty buffer for scans of `beams` beams holding up to `capacity` transitions.
    pub fn new(beams: usize, capacity: usize) -> Self {
        Self::with_features(beams, 0, capacity)
    }

    /// An empty buffer for the observations `arch` reads (scan, plus map features when
    /// its inputs include the map).
    pub fn for_arch(arch: &vxs_runtime::Arch, capacity: usize) -> Self {
        let beams = arch.beams as usize;
        Self::with_features(beams, arch.obs_len() - beams, capacity)
    }

    /// An empty buffer whose observations also carry `features` values per step.
    pub fn with_features(beams: usize, features: usize, capacity: usize) -> Self {
        Self {
            beams,
            features,
            capacity,
            episodes: VecDeque::new(),
            starts: vec![],
            transitions: 0,
            steps: 0,
            added: 0,
        }
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Sets the capacity (a run resumed with a different buffer size). Growing keeps every
    /// stored episode; shrinking evicts the oldest whole episodes until the rest fit.
    pub fn set_capacity(&mut self, capacity: usize) {
        self.capacity = capacity;
        let before = self.episodes.len();
        while self.transitions > self.capacity {
            let Some(old) = self.episodes.pop_front() else {
                break;
            };
            self.transitions -= old.transitions();
        }
        if self.episodes.len() != before {
            self.reindex();
        }
    }

    /// Stored transitions.
    pub fn transitions(&self) -> usize {
        self.transitions
    }

    /// Stored observations (transitions plus one per episode).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Stored episodes.
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    /// Episodes ever added.
    pub fn added(&self) -> u64 {
        self.added
    }

    /// The stored episodes, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &Episode> {
        self.episodes.iter()
    }

    fn reindex(&mut self) {
        self.starts.clear();
        let mut s = 0;
        for e in &self.episodes {
            self.starts.push(s);
            s += e.steps();
        }
        self.steps = s;
        self.transitions = self.episodes.iter().map(|e| e.transitions()).sum();
    }

    /// Adds a finished episode, evicting the oldest ones to stay within capacity. Episodes
    /// without a transition are ignored.
    pub fn add(&mut self, ep: Episode) -> Result<(), ReplayError> {
        if ep.beams != self.beams || ep.features != self.features {
            return Err(ReplayError::BadEpisode(format!(
                "{} beams + {} features, buffer holds {} + {}",
                ep.beams, ep.features, self.beams, self.features
            )));
        }
        if ep.transitions() > self.capacity {
            return Err(ReplayError::BadEpisode(format!(
                "{} transitions exceed the capacity {}",
                ep.transitions(),
                self.capacity
            )));
        }
        if ep.transitions() == 0 {
            return Ok(());
        }
        self.transitions += ep.transitions();
        self.episodes.push_back(ep);
        self.added += 1;
        while self.transitions > self.capacity {
            let old = self
                .episodes
                .pop_front()
                .expect("over capacity means non-empty");
            self.transitions -= old.transitions();
        }
        self.reindex();
        Ok(())
    }

    /// Samples `batch` sequences of `len` steps as tensors, scans normalised with
    /// `max_range` (see [`Batch`] for the step convention).
    pub fn sample(
        &self,
        batch: usize,
        len: usize,
        max_range: f32,
        rng: &mut Rng,
        device: &Device,
    ) -> Result<Batch, ReplayError> {
        self.sample_rows(None, batch, len, max_range, rng, device)
    }

    /// [`Replay::sample`] for `streams`: row `b` continues where row `b` of the previous
    /// call ended, so a recurrent state carried from that call's last step is the right
    /// start for this one. A row whose stream is new, whose episode has been evicted, or
    /// that reaches an episode's end goes on from the first step of a random stored
    /// episode (`is_first` marks the step; nothing is carried across it).
    pub fn sample_streams(
        &self,
        streams: &mut Streams,
        len: usize,
        max_range: f32,
        rng: &mut Rng,
        device: &Device,
    ) -> Result<Batch, ReplayError> {
        let batch = streams.rows;
        self.sample_rows(Some(streams), batch, len, max_range, rng, device)
    }

    /// The stored position of `c`: (episode index, step), `None` once evicted.
    fn locate(&self, c: StreamPos) -> Option<(usize, usize)> {
        let oldest = self.added.saturating_sub(self.episodes.len() as u64);
        let e = usize::try_from(c.episode.checked_sub(oldest)?).ok()?;
        let ep = self.episodes.get(e)?;
        (c.step < ep.steps()).then_some((e, c.step))
    }

    fn sample_rows(
        &self,
        mut streams: Option<&mut Streams>,
        batch: usize,
        len: usize,
        max_range: f32,
        rng: &mut Rng,
        device: &Device,
    ) -> Result<Batch, ReplayError> {
        if self.steps == 0 {
            return Err(ReplayError::Empty);
        }
        let n = batch * len;
        let width = self.beams + self.features;
        let mut obs = Vec::with_capacity(n * width);
        let mut act = Vec::with_capacity(n * 2);
        let (mut rew, mut cont, mut first) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        let lut: Vec<f32> = (0..=u16::MAX)
            .map(|mm| preprocess_range(mm as f32 / 1000.0, max_range))
            .collect();
        if let Some(st) = streams.as_deref_mut() {
            st.next.resize(batch, None);
        }
        for row in 0..batch {
            let (mut e, mut k, fresh) = match streams.as_deref_mut() {
                None => {
                    let g = rng.random_range(0..self.steps);
                    let e = self.starts.partition_point(|&s| s <= g) - 1;
                    (e, g - self.starts[e], false)
                }
                Some(st) => match st
                    .next
                    .get(row)
                    .copied()
                    .flatten()
                    .and_then(|c| self.locate(c))
                {
                    Some((e, k)) => (e, k, false),
                    // A new stream, or its episode was evicted: start at a random episode's
                    // first step, where the robot's own state starts too.
                    None => (rng.random_range(0..self.episodes.len()), 0, true),
                },
            };
            for i in 0..len {
                let ep = &self.episodes[e];
                obs.extend(ep.scan_mm(k).iter().map(|&mm| lut[mm as usize]));
                obs.extend(ep.features_q(k).iter().map(|&q| q as f32 / 65535.0));
                act.extend_from_slice(&ep.prev_action[k]);
                rew.push(ep.reward[k]);
                let last = k + 1 == ep.steps();
                cont.push(if last && ep.terminated { 0.0f32 } else { 1.0 });
                first.push(if k == 0 || (fresh && i == 0) {
                    1.0f32
                } else {
                    0.0
                });
                k += 1;
                if k == ep.steps() {
                    k = 0;
                    e = match streams {
                        None => (e + 1) % self.episodes.len(),
                        Some(_) => rng.random_range(0..self.episodes.len()),
                    };
                }
            }
            if let Some(slot) = streams.as_deref_mut().and_then(|st| st.next.get_mut(row)) {
                *slot = Some(StreamPos {
                    episode: self.added.saturating_sub(self.episodes.len() as u64) + e as u64,
                    step: k,
                });
            }
        }
        Ok(Batch {
            obs: Tensor::from_vec(obs, (batch, len, width), device)?,
            prev_action: Tensor::from_vec(act, (batch, len, 2), device)?,
            reward: Tensor::from_vec(rew, (batch, len), device)?,
            cont: Tensor::from_vec(cont, (batch, len), device)?,
            is_first: Tensor::from_vec(first, (batch, len), device)?,
        })
    }
}

mod file;
#[cfg(test)]
mod tests;
