//! The agent acting in a vector of simulated environments: batched filtering
//! (encode, `h = f(h, z, a)`, posterior mean), the actor's action plus exploration noise,
//! and the episodes cut for the replay buffer; plus deterministic evaluation on fresh seeds.
//!
//! One step is the computation `LearnedPolicy::step_trace` does for one robot, batched.

use super::Actor;
use crate::config::Steering;
use crate::metrics::EpisodeMetrics;
use crate::policy::learned::command;
use crate::policy::map_follower::steer_from_observation;
use crate::replay::Episode;
use crate::rng::{normal, Rng};
use crate::sim::{EnvConfig, MapPool, VecEnv};
use crate::wm::collect::record_step_rewarded;
use crate::wm::{env_observations, normalise_action, RssmState, WorldModel};
use candle_core::{Result, Tensor};
use rand::Rng as _;
use vxs_runtime::Arch;

/// How the collector chooses actions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActMode {
    /// Uniform random actions (prefill).
    Random,
    /// `tanh(mean)` plus Gaussian noise of this std, clamped to `[-1, 1]`.
    Mode(f64),
    /// A sample of the actor plus Gaussian noise of this std, clamped.
    Sample(f64),
}

/// Per-environment recurrent state of the acting agent.
pub struct Runner {
    state: RssmState,
    action: Tensor,
    arch: Arch,
}

impl Runner {
    /// Zero state for `n` environments.
    pub fn new(wm: &WorldModel, n: usize) -> Result<Self> {
        let arch = *wm.arch();
        Ok(Self {
            state: wm.initial(n)?,
            action: Tensor::zeros(
                (n, arch.action as usize),
                candle_core::DType::F32,
                wm.device(),
            )?,
            arch,
        })
    }

    /// The normalised actions for `obs` (rows of `arch.obs_len()` network inputs, see
    /// [`crate::wm::push_observation`]); `first[i]` starts env `i` from h = 0.
    /// Returns actions as the replay buffer stores them (normalised, clamped). Rows whose
    /// `teacher` entry is `Some` get the follower's command with that steering instead of
    /// the actor's (the recurrent state still runs, on the action taken).
    #[allow(clippy::too_many_arguments)]
    pub fn act(
        &mut self,
        wm: &WorldModel,
        actor: &Actor,
        obs: &[f32],
        first: &[bool],
        teacher: &[Option<Steering>],
        mode: ActMode,
        rng: &mut Rng,
    ) -> Result<Vec<[f32; 2]>> {
        let n = first.len();
        let dev = wm.device().clone();
        let rows = obs;
        let obs = Tensor::from_vec(obs.to_vec(), (n, self.arch.obs_len()), &dev)?;
        let keep: Vec<f32> = first.iter().map(|&f| if f { 0.0 } else { 1.0 }).collect();
        let keep = Tensor::from_vec(keep, (n, 1), &dev)?;
        let e = wm.encode(&obs)?;
        let rssm = wm.rssm();
        let prev = RssmState {
            h: self.state.h.broadcast_mul(&keep)?,
            z: self.state.z.broadcast_mul(&keep)?,
        };
        let a_prev = self.action.broadcast_mul(&keep)?;
        let h = rssm.deter_step(&prev, &a_prev)?.broadcast_mul(&keep)?;
        let z = rssm.posterior(&h, &e)?.mean;
        let state = RssmState { h, z }.detach();
        let feat = state.feat()?;
        let raw: Vec<Vec<f32>> = match mode {
            ActMode::Random => (0..n)
                .map(|_| vec![rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)])
                .collect(),
            ActMode::Mode(s) | ActMode::Sample(s) => {
                let a = if let ActMode::Sample(_) = mode {
                    actor.sample(&feat, rng)?.action
                } else {
                    actor.mode(&feat)?
                };
                let a = if s > 0.0 {
                    (a.clone() + (normal(rng, a.shape().clone(), &dev)? * s)?)?
                } else {
                    a
                };
                a.detach().to_vec2()?
            }
        };
        let w = self.arch.obs_len();
        let mut out: Vec<[f32; 2]> = raw
            .iter()
            .zip(rows.chunks_exact(w))
            .zip(teacher.iter().chain(std::iter::repeat(&None)))
            .map(|((a, row), t)| match t {
                Some(s) => normalise_action(
                    steer_from_observation(*s, row, self.arch.max_range),
                    &self.arch,
                ),
                None => normalise_action(command(a, &self.arch), &self.arch),
            })
            .collect();
        if self.arch.shield {
            // The robot's step caps the speed before the GRU reads the action; so does this.
            let beams = self.arch.beams as usize;
            for (a, row) in out.iter_mut().zip(rows.chunks_exact(w)) {
                *a = vxs_runtime::shield::apply(&row[..beams], *a, &self.arch);
            }
        }
        let flat: Vec<f32> = out.iter().flatten().copied().collect();
        self.action = Tensor::from_vec(flat, (n, 2), &dev)?;
        self.state = state;
        Ok(out)
    }
}

/// The robot map's path length (m) to its nearest reachable frontier in an env's current
/// state (`None` without a frontier or without a map).
fn frontier_path(env: &crate::sim::Env) -> Option<f32> {
    env.robot_map()
        .and_then(|m| m.frontier())
        .map(|f| f.path_length)
}

/// Extrinsic metrics of a finished training episode.
#[derive(Clone, Copy, Debug)]
pub struct Finished {
    /// Index of the environment.
    pub env: usize,
    /// Its metrics.
    pub metrics: EpisodeMetrics,
    /// Whether the follower drove it (`AgentConfig::teacher_drive`).
    pub teacher: bool,
}

/// A vector of environments driven by the agent, cutting episodes for the replay buffer.
pub struct Collector {
    /// Frontier progress weight (`AgentConfig::frontier_shaping`).
    shaping: f32,
    venv: VecEnv,
    open: Vec<Episode>,
    first: Vec<bool>,
    runner: Runner,
    arch: Arch,
    /// The follower's steering when it drives.
    steering: Steering,
    /// Probability that a starting episode is driven by the follower.
    teacher_drive: f64,
    /// Per environment: the follower drives its running episode.
    teacher: Vec<Option<Steering>>,
}

impl Collector {
    /// `n` environments on the maps of `pool` (a world converts into a one-map pool), reset
    /// from `seed`.
    pub fn new(
        pool: impl Into<MapPool>,
        cfg: EnvConfig,
        n: usize,
        wm: &WorldModel,
        seed: u64,
    ) -> std::result::Result<Self, String> {
        let arch = *wm.arch();
        let cfg = EnvConfig {
            map_features: arch.inputs.needs_pose(),
            ..cfg
        };
        let mut venv = VecEnv::from_pool(pool.into(), cfg, n).map_err(|e| e.to_string())?;
        venv.reset(seed).map_err(|e| e.to_string())?;
        let open = venv.envs().iter().map(Episode::from_env).collect();
        Ok(Self {
            shaping: 0.0,
            venv,
            open,
            first: vec![true; n],
            runner: Runner::new(wm, n).map_err(|e| e.to_string())?,
            arch: *wm.arch(),
            steering: Steering::Lanes,
            teacher_drive: 0.0,
            teacher: vec![None; n],
        })
    }

    /// The follower's steering for the episodes it drives.
    pub fn with_teacher(mut self, steering: Steering) -> Self {
        self.steering = steering;
        self
    }

    /// Probability that each episode starting from now on is driven by the follower (drawn
    /// from the collection rng when the episode starts). 0: the actor drives every episode.
    pub fn set_teacher_drive(&mut self, p: f64) {
        self.teacher_drive = p;
    }

    /// Adds the frontier progress term `k clamp(D - D', -0.06, 0.06)` to the rewards handed
    /// to the replay buffer (`AgentConfig::frontier_shaping`; the episode metrics keep the
    /// env's reward). `k = 0` is off.
    pub fn with_shaping(mut self, k: f32) -> Self {
        self.shaping = k;
        self
    }

    /// Steps every environment `ceil(steps / n)` times. Returns the finished episodes for
    /// the replay buffer, the number of steps taken, and the metrics of the finished ones.
    pub fn collect(
        &mut self,
        steps: usize,
        wm: &WorldModel,
        actor: &Actor,
        mode: ActMode,
        rng: &mut Rng,
    ) -> std::result::Result<(Vec<Episode>, usize, Vec<Finished>), String> {
        let n = self.venv.len();
        let rounds = steps.div_ceil(n).max(1);
        let (mut done, mut fin) = (Vec::new(), Vec::new());
        for _ in 0..rounds {
            for (t, &f) in self.teacher.iter_mut().zip(&self.first) {
                if f {
                    // No draw when off, so runs without the follower keep their rng stream.
                    let p = self.teacher_drive;
                    *t = (p > 0.0 && rng.random::<f64>() < p).then_some(self.steering);
                }
            }
            let obs = env_observations(self.venv.envs(), &self.arch);
            let acts = self
                .runner
                .act(wm, actor, &obs, &self.first, &self.teacher, mode, rng)
                .map_err(|e| e.to_string())?;
            let cmds: Vec<[f32; 2]> = acts.iter().map(|a| command(a, &self.arch)).collect();
            let k = self.shaping;
            let paths = |v: &VecEnv| -> Vec<Option<f32>> {
                if k > 0.0 {
                    v.envs().iter().map(frontier_path).collect()
                } else {
                    vec![None; n]
                }
            };
            let before = paths(&self.venv);
            self.venv.step(&cmds).map_err(|e| e.to_string())?;
            let after = paths(&self.venv);
            let out = self.venv.last_step();
            for (i, &act) in acts.iter().enumerate() {
                let ended = out.terminated[i] || out.truncated[i];
                // At an episode's end `after` is the next episode's start: no progress term.
                let progress = match (before[i], after[i]) {
                    (Some(d0), Some(d1)) if !ended => (d0 - d1).clamp(-0.06, 0.06),
                    _ => 0.0,
                };
                let reward = out.reward[i] + k * progress;
                // Episodes are handed over whole here; `restart` cuts the running ones.
                let piece =
                    record_step_rewarded(&mut self.open[i], act, out, i, usize::MAX, reward)
                        .map_err(|e| e.to_string())?;
                self.first[i] = piece.is_some();
                if let Some(ep) = piece {
                    done.push(ep);
                    if let Some(m) = out.finished[i] {
                        fin.push(Finished {
                            env: i,
                            metrics: m,
                            teacher: self.teacher[i].is_some(),
                        });
                    }
                }
            }
        }
        Ok((done, rounds * n, fin))
    }

    /// Hands over the unfinished episodes (not terminated) and restarts every environment
    /// from `seed`, so that a run and its resumed continuation see the same episodes.
    pub fn restart(&mut self, seed: u64) -> std::result::Result<Vec<Episode>, String> {
        self.venv.reset(seed).map_err(|e| e.to_string())?;
        let mut out = Vec::new();
        for (i, env) in self.venv.envs().iter().enumerate() {
            let ep = std::mem::replace(&mut self.open[i], Episode::from_env(env));
            if ep.transitions() > 0 {
                out.push(ep);
            }
            self.first[i] = true;
        }
        Ok(out)
    }
}

/// Runs the deterministic actor (`tanh(mean)`, posterior means: what the robot runs) for one
/// episode in each of `episodes` environments reset from `seed` (each on the map of `pool`
/// its episode seed picks); the metrics in env order.
pub fn evaluate(
    pool: impl Into<MapPool>,
    cfg: EnvConfig,
    wm: &WorldModel,
    actor: &Actor,
    episodes: usize,
    seed: u64,
) -> std::result::Result<Vec<EpisodeMetrics>, String> {
    let mut c = Collector::new(pool, cfg, episodes.max(1), wm, seed)?;
    let mut rng = crate::rng::seeded(seed);
    let mut got: Vec<Option<EpisodeMetrics>> = vec![None; episodes.max(1)];
    while got.iter().any(|g| g.is_none()) {
        let (_, _, fin) = c.collect(1, wm, actor, ActMode::Mode(0.0), &mut rng)?;
        for f in fin {
            got[f.env].get_or_insert(f.metrics);
        }
    }
    Ok(got.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::sim::{BuiltinEnv, World, START_CLEARANCE};
    use candle_core::{DType, Device};
    use candle_nn::{VarBuilder, VarMap};

    #[test]
    fn the_follower_drives_the_episodes_teacher_drive_gives_it() {
        let mut config = Config::preset("debug").unwrap();
        config.arch.inputs = vxs_runtime::Inputs::ScanMap;
        config.arch.shield = true;
        let arch = config.arch;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let wm = WorldModel::new(&arch, &config.world_model, vb.clone()).unwrap();
        let actor = Actor::new(&arch, vb.pp("actor")).unwrap();
        let map = std::sync::Arc::new(BuiltinEnv::Complex.load_map().unwrap());
        let world = std::sync::Arc::new(World::new(map, START_CLEARANCE).unwrap());
        let cfg = EnvConfig {
            max_steps: 40,
            ..EnvConfig::default()
        };
        // One step: the row the follower drives gets its (shield-capped) command for that
        // row's network input; the other row the actor's.
        let mut c = Collector::new(&world, cfg, 2, &wm, 5).unwrap();
        let obs = env_observations(c.venv.envs(), &arch);
        let mut rng = crate::rng::seeded(9);
        for steering in [Steering::Lanes, Steering::Field] {
            let teacher = [Some(steering), None];
            let acts = c
                .runner
                .act(
                    &wm,
                    &actor,
                    &obs,
                    &[true, true],
                    &teacher,
                    ActMode::Mode(0.0),
                    &mut rng,
                )
                .unwrap();
            let row = &obs[..arch.obs_len()];
            let want =
                normalise_action(steer_from_observation(steering, row, arch.max_range), &arch);
            let want = vxs_runtime::shield::apply(&row[..arch.beams as usize], want, &arch);
            assert_eq!(acts[0], want);
            let actor_only = c
                .runner
                .act(
                    &wm,
                    &actor,
                    &obs,
                    &[true, true],
                    &[None, None],
                    ActMode::Mode(0.0),
                    &mut rng,
                )
                .unwrap();
            assert_eq!(acts[1], actor_only[1], "the actor's row is untouched");
        }
        // Whole episodes: off gives the episodes of a collector that never heard of the
        // follower (no rng draw); on, every finished episode says the follower drove it.
        let run = |p: Option<f64>| {
            let mut c = Collector::new(&world, cfg, 2, &wm, 5)
                .unwrap()
                .with_teacher(Steering::Field);
            if let Some(p) = p {
                c.set_teacher_drive(p);
            }
            let mut rng = crate::rng::seeded(9);
            let (eps, _, fin) = c
                .collect(160, &wm, &actor, ActMode::Random, &mut rng)
                .unwrap();
            let sig: Vec<(usize, f64, Vec<u16>)> = eps
                .iter()
                .map(|e| {
                    (
                        e.transitions(),
                        e.total_reward(),
                        e.scan_mm(e.steps() - 1).to_vec(),
                    )
                })
                .collect();
            (sig, fin)
        };
        let (plain, _) = run(None);
        let (off, fin_off) = run(Some(0.0));
        assert!(!fin_off.is_empty() && fin_off.iter().all(|f| !f.teacher));
        assert_eq!(plain, off);
        let (on, fin_on) = run(Some(1.0));
        assert!(!fin_on.is_empty() && fin_on.iter().all(|f| f.teacher));
        assert_ne!(
            on, plain,
            "the follower does not drive like the random prefill"
        );
    }

    #[test]
    fn frontier_shaping_changes_only_the_stored_rewards_and_is_bounded() {
        let mut config = Config::preset("debug").unwrap();
        config.arch.inputs = vxs_runtime::Inputs::ScanMap;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let wm = WorldModel::new(&config.arch, &config.world_model, vb.clone()).unwrap();
        let actor = Actor::new(&config.arch, vb.pp("actor")).unwrap();
        let map = std::sync::Arc::new(BuiltinEnv::Complex.load_map().unwrap());
        let world = std::sync::Arc::new(World::new(map, START_CLEARANCE).unwrap());
        let cfg = EnvConfig {
            max_steps: 60,
            ..EnvConfig::default()
        };
        let run = |k: f32| {
            let mut c = Collector::new(&world, cfg, 2, &wm, 5)
                .unwrap()
                .with_shaping(k);
            let mut rng = crate::rng::seeded(9);
            let (eps, _, fin) = c
                .collect(240, &wm, &actor, ActMode::Random, &mut rng)
                .unwrap();
            let stored: Vec<f64> = eps.iter().map(|e| e.total_reward()).collect();
            let env: Vec<f64> = fin.iter().map(|f| f.metrics.ret).collect();
            (
                stored,
                env,
                eps.iter().map(|e| e.transitions()).collect::<Vec<_>>(),
            )
        };
        let (plain, env_plain, len) = run(0.0);
        let (shaped, env_shaped, len2) = run(10.0);
        assert_eq!(len, len2, "shaping does not change what the robot does");
        assert_eq!(env_plain, env_shaped, "nor the reported returns");
        assert!(!plain.is_empty());
        let mut differs = false;
        for ((p, s), n) in plain.iter().zip(&shaped).zip(&len) {
            assert!(
                (s - p).abs() <= 10.0 * 0.06 * *n as f64 + 1e-3,
                "{s} vs {p}"
            );
            differs |= (s - p).abs() > 1e-6;
        }
        assert!(differs, "the progress term was never non-zero");
    }
}
