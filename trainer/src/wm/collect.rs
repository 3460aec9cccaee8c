//! Experience from the simulator: a [`VecEnv`] driven by one [`Policy`] per environment,
//! cut into whole [`Episode`]s for the replay buffer.

use super::batch::normalise_action;
use super::train::TransitionSource;
use crate::policy::{Policy, PolicyContext};
use crate::replay::{Episode, ReplayError};
use crate::rng::Rng;
use crate::sim::{episode_seed, VecEnv, VecStep};
use vxs_runtime::Arch;

/// Collects episodes from a vector of environments.
pub struct SimSource {
    venv: VecEnv,
    policies: Vec<Box<dyn Policy>>,
    open: Vec<Episode>,
    episode: Vec<u64>,
    seed: u64,
    arch: Arch,
    chunk: usize,
}

impl SimSource {
    /// Resets `venv` with `seed`; `policies` must hold one policy per environment.
    pub fn new(
        mut venv: VecEnv,
        mut policies: Vec<Box<dyn Policy>>,
        seed: u64,
        arch: Arch,
    ) -> Result<Self, String> {
        if policies.len() != venv.len() || venv.is_empty() {
            return Err(format!(
                "{} policies for {} environments",
                policies.len(),
                venv.len()
            ));
        }
        venv.reset(seed).map_err(|e| e.to_string())?;
        let open = venv.envs().iter().map(Episode::from_env).collect();
        for (i, p) in policies.iter_mut().enumerate() {
            p.reset(episode_seed(seed ^ 0x5eed, i, 0));
        }
        let n = venv.len();
        Ok(Self {
            venv,
            policies,
            open,
            episode: vec![0; n],
            seed,
            arch,
            chunk: usize::MAX,
        })
    }
}

impl SimSource {
    /// Hands over a running episode every `transitions` transitions as its own (not
    /// terminated) piece, so the replay buffer fills before long episodes end. The next piece
    /// starts at the last scan and, like an episode start, from h = 0.
    pub fn with_chunk(mut self, transitions: usize) -> Self {
        self.chunk = transitions.max(1);
        self
    }
}

/// Appends env `i`'s part of a batched `step` to its open episode `open` (`action` is the
/// normalised action that led to it; the episode's last scan where it just ended). When
/// the episode ended, or `open` reached `chunk` transitions, returns that piece (marked
/// terminated on a collision) and starts the next one from the env's current observation.
pub fn record_step(
    open: &mut Episode,
    action: [f32; 2],
    step: &VecStep,
    i: usize,
    chunk: usize,
) -> Result<Option<Episode>, ReplayError> {
    record_step_rewarded(open, action, step, i, chunk, step.reward[i])
}

/// [`record_step`] storing `reward` (e.g. the env's reward plus a shaping term) instead of
/// the env's.
pub fn record_step_rewarded(
    open: &mut Episode,
    action: [f32; 2],
    step: &VecStep,
    i: usize,
    chunk: usize,
    reward: f32,
) -> Result<Option<Episode>, ReplayError> {
    let ended = step.terminated[i] || step.truncated[i];
    let (scan, arrived) = if ended {
        (&step.final_obs[i], &step.final_features[i][..])
    } else {
        (&step.obs[i], &step.features[i][..])
    };
    open.push_with(action, reward, scan, arrived)?;
    if !ended && open.transitions() < chunk {
        return Ok(None);
    }
    let mut piece = std::mem::replace(
        open,
        Episode::with_features(&step.obs[i], &step.features[i]),
    );
    piece.set_terminated(step.terminated[i]);
    Ok(Some(piece))
}

impl TransitionSource for SimSource {
    fn collect(&mut self, steps: usize, _rng: &mut Rng) -> Result<(Vec<Episode>, usize), String> {
        let n = self.venv.len();
        let rounds = steps.div_ceil(n).max(1);
        let mut done = Vec::new();
        for _ in 0..rounds {
            let mut actions = Vec::with_capacity(n);
            for (i, p) in self.policies.iter_mut().enumerate() {
                let env = &self.venv.envs()[i];
                actions.push(
                    p.act(env.obs(), &PolicyContext::from_env(env))
                        .map_err(|e| e.to_string())?,
                );
            }
            let out = self.venv.step(&actions).map_err(|e| e.to_string())?;
            for (i, act) in actions.iter().enumerate() {
                let a = normalise_action(*act, &self.arch);
                let piece = record_step(&mut self.open[i], a, out, i, self.chunk)
                    .map_err(|e| e.to_string())?;
                if let Some(piece) = piece {
                    done.push(piece);
                    if out.terminated[i] || out.truncated[i] {
                        self.episode[i] += 1;
                        let seed = episode_seed(self.seed ^ 0x5eed, i, self.episode[i]);
                        self.policies[i].reset(seed);
                    }
                }
            }
        }
        Ok((done, rounds * n))
    }
}
