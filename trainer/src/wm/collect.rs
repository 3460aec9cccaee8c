//! Experience from the simulator: a [`VecEnv`] driven by one [`Policy`] per environment,
//! cut into whole [`Episode`]s for the replay buffer.

use super::batch::normalise_action;
use super::train::TransitionSource;
use crate::policy::{Policy, PolicyContext};
use crate::replay::Episode;
use crate::rng::Rng;
use crate::sim::{episode_seed, VecEnv};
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
        let obs = venv.reset(seed).map_err(|e| e.to_string())?.to_vec();
        let open = obs.iter().map(|o| Episode::new(o)).collect();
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
                let ended = out.terminated[i] || out.truncated[i];
                let scan = if ended {
                    &out.final_obs[i]
                } else {
                    &out.obs[i]
                };
                self.open[i]
                    .push(a, out.reward[i], scan)
                    .map_err(|e| e.to_string())?;
                if ended {
                    let mut ep = std::mem::replace(&mut self.open[i], Episode::new(&out.obs[i]));
                    ep.set_terminated(out.terminated[i]);
                    done.push(ep);
                    self.episode[i] += 1;
                    self.policies[i].reset(episode_seed(self.seed ^ 0x5eed, i, self.episode[i]));
                } else if self.open[i].transitions() >= self.chunk {
                    done.push(std::mem::replace(
                        &mut self.open[i],
                        Episode::new(&out.obs[i]),
                    ));
                }
            }
        }
        Ok((done, rounds * n))
    }
}
