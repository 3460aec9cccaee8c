//! N environments stepped in parallel (rayon), with same-step auto-reset.
//!
//! Auto-reset: when env `i` terminates or truncates in `step`, its final observation goes to
//! `final_obs[i]`, its episode metrics to `finished[i]`, and it is reset at once with its
//! next seed, so `obs[i]` is already the first scan of the new episode (and `info[i]` is
//! still the final step's info). `terminated[i]` / `truncated[i]` say the returned reward
//! ended an episode. Env `i`'s `k`-th episode uses [`episode_seed`]`(seed, i, k)`.
//!
//! On a [`MapPool`] every episode (at `reset` and at auto-reset) first moves its env to the
//! map its seed picks ([`MapPool::prepare`]); a one-map pool is exactly [`VecEnv::new`].

use std::sync::Arc;

use rayon::prelude::*;

use super::env::{Env, EnvConfig, EnvError, Info};
use super::lidar::{Scan, MAX_RANGE, NUM_BEAMS};
use super::pool::MapPool;
use super::seed::episode_seed;
use super::world::World;
use crate::metrics::{EpisodeMetrics, EpisodeRecorder};

/// Outputs of one batched step; buffers are reused between steps.
#[derive(Debug, Clone)]
pub struct VecStep {
    /// Observation per env (first scan of a new episode where one just ended).
    pub obs: Vec<Scan>,
    /// Reward per env.
    pub reward: Vec<f32>,
    /// Episode ended by collision.
    pub terminated: Vec<bool>,
    /// Episode ended by the step limit.
    pub truncated: Vec<bool>,
    /// Info of the step just taken.
    pub info: Vec<Info>,
    /// Last observation of the episode that ended (meaningful where done).
    pub final_obs: Vec<Scan>,
    /// The robot map's features of `obs[i]` (`Env::features`; empty unless the envs run
    /// the mapper).
    pub features: Vec<Vec<f32>>,
    /// The robot map's features of `final_obs[i]`.
    pub final_features: Vec<Vec<f32>>,
    /// Metrics of the episode that ended in this step.
    pub finished: Vec<Option<EpisodeMetrics>>,
}

/// A vector of environments on one world or a pool of maps.
#[derive(Debug)]
pub struct VecEnv {
    pool: MapPool,
    cfg: EnvConfig,
    envs: Vec<Env>,
    recorders: Vec<EpisodeRecorder>,
    episodes: Vec<u64>,
    seed: u64,
    out: VecStep,
}

impl VecEnv {
    /// `n` envs sharing `world` (a one-map pool).
    pub fn new(world: Arc<World>, cfg: EnvConfig, n: usize) -> Result<Self, EnvError> {
        Self::from_pool(MapPool::single(world), cfg, n)
    }

    /// `n` envs whose episodes draw their map (and moving obstacles) from `pool`; `cfg` is
    /// every episode's setting except the obstacles of the pool's dynamic episodes.
    pub fn from_pool(pool: MapPool, cfg: EnvConfig, n: usize) -> Result<Self, EnvError> {
        let envs = (0..n)
            .map(|_| Env::new(Arc::clone(pool.world(0)), cfg))
            .collect::<Result<Vec<_>, _>>()?;
        let blank = [MAX_RANGE; NUM_BEAMS];
        Ok(Self {
            pool,
            cfg,
            recorders: (0..n).map(|_| EpisodeRecorder::default()).collect(),
            envs,
            episodes: vec![0; n],
            seed: 0,
            out: VecStep {
                obs: vec![blank; n],
                reward: vec![0.0; n],
                terminated: vec![false; n],
                truncated: vec![false; n],
                info: vec![Info::default(); n],
                final_obs: vec![blank; n],
                features: vec![Vec::new(); n],
                final_features: vec![Vec::new(); n],
                finished: vec![None; n],
            },
        })
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// True when there are no envs.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    /// The maps episodes draw from.
    pub fn pool(&self) -> &MapPool {
        &self.pool
    }
    /// The outputs of the latest [`VecEnv::step`].
    pub fn last_step(&self) -> &VecStep {
        &self.out
    }

    /// The envs (e.g. to build policy contexts).
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Resets every env with `episode_seed(seed, i, 0)`; returns the first scans.
    pub fn reset(&mut self, seed: u64) -> Result<&[Scan], EnvError> {
        self.seed = seed;
        let out = &mut self.out;
        let (pool, cfg) = (&self.pool, &self.cfg);
        self.envs
            .par_iter_mut()
            .zip(self.recorders.par_iter_mut())
            .zip(out.obs.par_iter_mut())
            .enumerate()
            .try_for_each(|(i, ((env, rec), obs))| {
                let s = episode_seed(seed, i, 0);
                pool.prepare(env, cfg, s);
                *obs = env.reset(s)?;
                rec.start(env);
                Ok::<(), EnvError>(())
            })?;
        self.episodes.fill(0);
        Ok(&self.out.obs)
    }

    /// Steps env `i` with `actions[i]`, in parallel; auto-resets finished envs. A wrong
    /// number of actions or a non-finite action is an error (envs before the bad one in
    /// rayon's order may already have stepped).
    pub fn step(&mut self, actions: &[[f32; 2]]) -> Result<&VecStep, EnvError> {
        if actions.len() != self.envs.len() {
            return Err(EnvError::BatchSize {
                expected: self.envs.len(),
                got: actions.len(),
            });
        }
        let seed = self.seed;
        let out = &mut self.out;
        let (pool, cfg) = (&self.pool, &self.cfg);
        self.envs
            .par_iter_mut()
            .zip(self.recorders.par_iter_mut())
            .zip(self.episodes.par_iter_mut())
            .zip(out.obs.par_iter_mut())
            .zip(out.reward.par_iter_mut())
            .zip(out.terminated.par_iter_mut())
            .zip(out.truncated.par_iter_mut())
            .zip(out.info.par_iter_mut())
            .zip(out.final_obs.par_iter_mut())
            .zip(out.features.par_iter_mut())
            .zip(out.final_features.par_iter_mut())
            .zip(out.finished.par_iter_mut())
            .enumerate()
            .try_for_each(
                |(
                    i,
                    (
                        (
                            (((((((((env, rec), ep), obs), rew), term), trunc), info), fin), feat),
                            fin_f,
                        ),
                        done,
                    ),
                )| {
                    let s = env.step(actions[i])?;
                    rec.record(&s);
                    *rew = s.reward;
                    *term = s.terminated;
                    *trunc = s.truncated;
                    *info = s.info;
                    *done = None;
                    if s.terminated || s.truncated {
                        *fin = s.obs;
                        fin_f.clear();
                        fin_f.extend_from_slice(env.features());
                        *done = Some(rec.metrics());
                        *ep += 1;
                        let s = episode_seed(seed, i, *ep);
                        pool.prepare(env, cfg, s);
                        *obs = env.reset(s)?;
                        rec.start(env);
                    } else {
                        *obs = s.obs;
                    }
                    feat.clear();
                    feat.extend_from_slice(env.features());
                    Ok::<(), EnvError>(())
                },
            )?;
        Ok(&self.out)
    }
}
