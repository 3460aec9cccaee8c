//! The off-policy training loop shared by SAC and TD3: collect with the current actor (plus
//! the algorithm's exploration) through a [`VecEnv`], warm up with uniform random actions,
//! update every `train_every` env steps, evaluate the deterministic actor on fixed seeds,
//! checkpoint atomically into `DIR/checkpoint/`, log to `DIR/log.jsonl` (a continued run
//! first writes a `resume` record, [`crate::run_log`]), draw `DIR/curves.png`.
//!
//! Resume is bit-exact: at every checkpoint the running episodes are handed to the replay
//! buffer (as truncated pieces, which bootstrap) and the envs are reset from a seed derived
//! from the step count, so an uninterrupted run and a resumed one continue from the same
//! state. The update schedule is a function of the step count, not of loop state.

use super::{rows2, Agent, Algo, Sac, Td3, Terms, Transitions, Update};
use crate::checkpoint::{Checkpoint, CheckpointMeta, Counters, SaveRequest};
use crate::config::Config;
use crate::metrics::{EpisodeMetrics, EpisodeRecorder, Summary};
use crate::policy::learned::command;
use crate::replay::{Episode, Replay};
use crate::rng::{seeded, Rng};
use crate::sim::{episode_seed, Env, EnvConfig, MapPool, VecEnv};
use crate::wm::collect::record_step;
use crate::wm::{conv_op, env_observations, TrainError};
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rand::Rng as _;
use std::io::Write;
use std::path::Path;
use vxs_runtime::Arch;

/// Seed of the first evaluation episode; evaluation `k` of every round uses `EVAL_SEED + k`.
pub const EVAL_SEED: u64 = 1_000_003;

/// Seeds of the episodes [`OffPolicyTrainer::evaluate`] runs: `EVAL_SEED + k`.
pub fn eval_episode_seeds(episodes: usize) -> Vec<u64> {
    (0..episodes.max(1) as u64).map(|k| EVAL_SEED + k).collect()
}

/// Log a line for every this many updates.
const LOG_EVERY: u64 = 50;

/// What the loop reports after every vector step (for a progress bar).
#[derive(Clone, Debug, Default)]
pub struct Progress {
    /// Counters so far.
    pub counters: Counters,
    /// Terms of the latest applied update.
    pub terms: Terms,
    /// Return of the latest finished training episode.
    pub train_return: Option<f64>,
    /// Mean return and coverage of the latest evaluation.
    pub eval: Option<(f64, f64)>,
}

/// A SAC or TD3 run: config, agent, replay buffer, RNG and counters.
pub struct OffPolicyTrainer {
    /// The resolved configuration (saved with each checkpoint).
    pub config: Config,
    /// Which agent.
    pub algo: Algo,
    /// Progress counters (`updates` counts applied agent updates).
    pub counters: Counters,
    varmap: VarMap,
    agent: Box<dyn Agent>,
    replay: Replay,
    rng: Rng,
    streak: usize,
}

fn src(e: impl std::fmt::Display) -> TrainError {
    TrainError::Source(e.to_string())
}

fn build(
    config: &Config,
    algo: Algo,
    rng: &mut Rng,
) -> Result<(VarMap, Box<dyn Agent>), TrainError> {
    let varmap = VarMap::new();
    let ops = conv_op(config.world_model.conv_op);
    let agent: Box<dyn Agent> = match algo {
        Algo::Sac => Box::new(Sac::new(&config.arch, &config.sac, ops, &varmap, rng)?),
        Algo::Td3 => Box::new(Td3::new(&config.arch, &config.td3, ops, &varmap, rng)?),
    };
    Ok((varmap, agent))
}

/// Network inputs `[N, arch.obs_len()]` of each env's current observation.
pub fn obs_tensor(envs: &[Env], arch: &Arch) -> candle_core::Result<Tensor> {
    let v = env_observations(envs, arch);
    Tensor::from_vec(v, (envs.len(), arch.obs_len()), &Device::Cpu)
}

impl OffPolicyTrainer {
    /// A fresh run of `algo` (sets `config.off_policy.algo`), weights from `config.seed`.
    pub fn new(mut config: Config, algo: Algo) -> Result<Self, TrainError> {
        if config.arch.shield {
            return Err(TrainError::Source(
                "arch.shield: the collision shield is implemented for DREAMer-VXS only".into(),
            ));
        }
        config.off_policy.algo = Some(algo);
        let mut rng = seeded(config.seed);
        let (varmap, agent) = build(&config, algo, &mut rng)?;
        Ok(Self {
            replay: Replay::for_arch(&config.arch, config.replay.capacity),
            config,
            algo,
            counters: Counters::default(),
            varmap,
            agent,
            rng,
            streak: 0,
        })
    }

    /// Continues the run saved in `out/checkpoint` exactly where it stopped.
    pub fn resume(out: &Path) -> Result<Self, TrainError> {
        let ck = Checkpoint::load(&out.join("checkpoint"), &Device::Cpu)?;
        let config = ck.config.clone();
        let algo = config.off_policy.algo.ok_or_else(|| {
            crate::checkpoint::CheckpointError::Mismatch(
                "off_policy.algo is empty, not sac or td3 (a DREAMer-VXS run?)".into(),
            )
        })?;
        let mut scratch = seeded(0);
        let (varmap, mut agent) = build(&config, algo, &mut scratch)?;
        ck.apply_weights(&varmap)?;
        agent.load_optimisers(&ck)?;
        let replay = match ck.replay {
            Some(ref r) => r.clone(),
            None => Replay::for_arch(&config.arch, config.replay.capacity),
        };
        Ok(Self {
            rng: ck.rng()?,
            counters: ck.meta.counters,
            config,
            algo,
            varmap,
            agent,
            replay,
            streak: 0,
        })
    }

    /// Every parameter by name.
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// The agent.
    pub fn agent(&self) -> &dyn Agent {
        self.agent.as_ref()
    }

    /// The replay buffer.
    pub fn replay(&self) -> &Replay {
        &self.replay
    }

    /// Writes the run into `out/checkpoint` (atomically).
    pub fn save(&self, out: &Path) -> Result<CheckpointMeta, TrainError> {
        let (main, extra) = self.agent.optimisers();
        let replay = self
            .config
            .replay
            .save_with_checkpoint
            .then_some(&self.replay);
        Ok(Checkpoint::save_with(
            &out.join("checkpoint"),
            &SaveRequest {
                config: &self.config,
                varmap: &self.varmap,
                adam: main,
                replay,
                counters: self.counters,
                rng: &self.rng,
            },
            &extra,
            None,
        )?)
    }

    /// One update on a batch of transitions sampled from the replay buffer. Non-finite
    /// updates are skipped and counted; too many in a row is an error.
    pub fn update(&mut self) -> Result<Update, TrainError> {
        let b = self.replay.sample(
            self.config.off_policy.batch,
            2,
            self.config.arch.max_range,
            &mut self.rng,
            &Device::Cpu,
        )?;
        let t = Transitions::from_batch(&b)?;
        let u = self.agent.update(&t, &mut self.rng)?;
        match u {
            Update::Applied(_) => {
                self.streak = 0;
                self.counters.updates += 1;
            }
            Update::Skipped => {
                self.streak += 1;
                self.counters.nonfinite_skips += 1;
                if self.streak >= self.config.off_policy.max_nonfinite.max(1) {
                    return Err(TrainError::NonFinite(self.streak));
                }
            }
        }
        Ok(u)
    }

    /// Updates due after `env_steps` steps: `updates_per_train` every `train_every` steps
    /// after the warm-up.
    fn due(&self, env_steps: u64) -> u64 {
        let o = &self.config.off_policy;
        let w = o.warmup as u64;
        if env_steps < w {
            0
        } else {
            (env_steps - w) / o.train_every as u64 * o.updates_per_train as u64
        }
    }

    /// Runs the deterministic actor for `episodes` episodes, from [`eval_episode_seeds`], on
    /// `pool` (a world, or a pool: each episode on the map its seed picks).
    pub fn evaluate(
        &self,
        pool: impl Into<MapPool>,
        env_cfg: EnvConfig,
        episodes: usize,
    ) -> Result<Summary, TrainError> {
        let pool: MapPool = pool.into();
        let arch = self.config.arch;
        let env_cfg = EnvConfig {
            map_features: arch.inputs.needs_pose(),
            ..env_cfg
        };
        let mut env = Env::new(pool.world(0).clone(), env_cfg).map_err(src)?;
        let mut out: Vec<EpisodeMetrics> = Vec::with_capacity(episodes);
        for seed in eval_episode_seeds(episodes) {
            pool.prepare(&mut env, &env_cfg, seed);
            env.reset(seed).map_err(src)?;
            let mut rec = EpisodeRecorder::default();
            rec.start(&env);
            loop {
                let x = obs_tensor(std::slice::from_ref(&env), &arch)?;
                let a = rows2(&self.agent.act(&x)?)?[0];
                let s = env.step(command(&a, &arch)).map_err(src)?;
                rec.record(&s);
                if s.terminated || s.truncated {
                    break;
                }
            }
            out.push(rec.metrics());
        }
        Ok(Summary::new(out))
    }

    /// Trains until `off_policy.total_steps` env steps on `pool` (one world, or a
    /// [`MapPool`] training and evaluation episodes draw their maps from); see the module docs.
    pub fn run(
        &mut self,
        pool: impl Into<MapPool>,
        env_cfg: EnvConfig,
        out: &Path,
        mut on_step: impl FnMut(&Progress),
    ) -> Result<(), TrainError> {
        let pool: MapPool = pool.into();
        std::fs::create_dir_all(out).map_err(TrainError::Log)?;
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(out.join("log.jsonl"))
            .map_err(TrainError::Log)?;
        std::fs::write(out.join("config.toml"), self.config.to_toml()).map_err(TrainError::Log)?;
        let o = self.config.off_policy.clone();
        let arch = self.config.arch;
        let n = o.envs;
        let env_cfg = EnvConfig {
            map_features: arch.inputs.needs_pose(),
            ..env_cfg
        };
        let mut venv = VecEnv::from_pool(pool.clone(), env_cfg, n).map_err(src)?;
        let seed = self.config.seed;
        let segment = |steps: u64| episode_seed(seed ^ 0x0ff_b01c, 0, steps);
        venv.reset(segment(self.counters.env_steps)).map_err(src)?;
        let mut open: Vec<Episode> = venv.envs().iter().map(Episode::from_env).collect();
        let mut last_ck = self.counters.env_steps;
        let mut prog = Progress {
            counters: self.counters,
            ..Progress::default()
        };
        let mut line = |rec: serde_json::Value| -> Result<(), TrainError> {
            writeln!(log, "{rec}").map_err(TrainError::Log)
        };
        if self.counters.env_steps > 0 {
            line(crate::run_log::resume_record(self.counters.env_steps))?;
        }
        while (self.counters.env_steps as usize) < o.total_steps {
            let acts: Vec<[f32; 2]> = if (self.counters.env_steps as usize) < o.warmup {
                (0..n)
                    .map(|_| {
                        [
                            self.rng.random_range(-1.0f32..=1.0),
                            self.rng.random_range(-1.0f32..=1.0),
                        ]
                    })
                    .collect()
            } else {
                let x = obs_tensor(venv.envs(), &arch)?;
                rows2(&self.agent.explore(&x, &mut self.rng)?)?
            };
            let cmds: Vec<[f32; 2]> = acts.iter().map(|a| command(a, &arch)).collect();
            let step = venv.step(&cmds).map_err(src)?;
            for i in 0..n {
                if let Some(ep) = record_step(&mut open[i], acts[i], step, i, o.chunk)? {
                    self.replay.add(ep)?;
                    self.counters.episodes += 1;
                }
                if let Some(m) = &step.finished[i] {
                    prog.train_return = Some(m.ret);
                    line(serde_json::json!({
                        "kind": "episode",
                        "env_steps": self.counters.env_steps + n as u64,
                        "return": m.ret,
                        "coverage": m.coverage,
                        "steps": m.steps,
                        "collision": m.collision,
                    }))?;
                }
            }
            let before = self.counters.env_steps;
            self.counters.env_steps += n as u64;
            let due = self.due(self.counters.env_steps);
            while self.replay.transitions() > 0
                && self.counters.updates + self.counters.nonfinite_skips < due
            {
                if let Update::Applied(terms) = self.update()? {
                    if self.counters.updates.is_multiple_of(LOG_EVERY) || self.counters.updates == 1
                    {
                        let mut rec = serde_json::Map::new();
                        rec.insert("kind".into(), "update".into());
                        rec.insert("env_steps".into(), self.counters.env_steps.into());
                        rec.insert("updates".into(), self.counters.updates.into());
                        for (k, v) in &terms {
                            rec.insert(k.clone(), (*v).into());
                        }
                        line(serde_json::Value::Object(rec))?;
                    }
                    prog.terms = terms;
                }
            }
            if o.eval_every > 0
                && before / o.eval_every as u64 != self.counters.env_steps / o.eval_every as u64
            {
                let s = self.evaluate(&pool, env_cfg, o.eval_episodes)?;
                prog.eval = Some((s.mean.ret, s.mean.coverage));
                line(serde_json::json!({
                    "kind": "eval",
                    "env_steps": self.counters.env_steps,
                    "updates": self.counters.updates,
                    "return": s.mean.ret,
                    "return_ci95": s.ci95.ret,
                    "coverage": s.mean.coverage,
                    "collision": s.mean.collision,
                    "eqs": s.mean.eqs,
                    "ees": s.mean.ees,
                    "episodes": s.episodes.len(),
                }))?;
                plot_curves(out).map_err(src)?;
            }
            let ck_due = o.checkpoint_every > 0
                && self.counters.env_steps - last_ck >= o.checkpoint_every as u64;
            let stop =
                crate::interrupt::requested() && (ck_due || !crate::interrupt::at_checkpoint());
            let end = stop || self.counters.env_steps as usize >= o.total_steps;
            if end || ck_due {
                for (i, ep) in open.iter_mut().enumerate() {
                    let piece = std::mem::replace(ep, Episode::from_env(&venv.envs()[i]));
                    if piece.transitions() > 0 {
                        self.replay.add(piece)?;
                        self.counters.episodes += 1;
                    }
                }
                self.save(out)?;
                last_ck = self.counters.env_steps;
                if !end {
                    venv.reset(segment(self.counters.env_steps)).map_err(src)?;
                    open = venv.envs().iter().map(Episode::from_env).collect();
                }
            }
            if stop {
                break;
            }
            prog.counters = self.counters;
            on_step(&prog);
        }
        plot_curves(out).map_err(src)
    }
}

/// Draws `DIR/curves.png` (return and coverage against env steps: evaluation means and
/// training episodes) from `DIR/log.jsonl`, as `vxs train` does for DREAMer-VXS runs.
pub fn plot_curves(dir: &Path) -> Result<(), String> {
    let text = std::fs::read_to_string(dir.join("log.jsonl")).map_err(|e| e.to_string())?;
    crate::agent::curves::Curves::from_log(&text).save_png(&dir.join("curves.png"))
}
