//! The DREAMer-VXS training loop (paper Algorithm 1): collect with the actor and annealed
//! exploration noise, every `train_every` environment steps do `updates_per_train`
//! world-model updates and `behaviour_updates` actor-critic updates in imagination, evaluate
//! every `eval_every` steps on fresh seeds, checkpoint atomically, resume bit for bit.
//!
//! Resume is exact because a checkpoint is also a collection boundary: at every checkpoint the
//! running episodes are handed to the replay buffer (as unfinished pieces) and every
//! environment restarts from a seed derived from the step count, in the uninterrupted run
//! and in the resumed one alike.

use super::behaviour::{Behaviour, Imitation};
use super::collect::{evaluate, ActMode, Collector};
use super::starts::{follower_targets, posterior_states_from};
use crate::checkpoint::{Checkpoint, CheckpointMeta, Counters, SaveRequest};
use crate::config::Config;
use crate::metrics::{mean_ci95, EpisodeMetrics};
use crate::nn::{he_init, Adam};
use crate::replay::Replay;
use crate::rng::seeded;
use crate::sim::{episode_seed, EnvConfig, MapPool};
use crate::wm::carry::Carry;
use crate::wm::train::{is_wm, Extra};
use crate::wm::{RssmState, TrainError, UpdateReport, WmTrainer, WorldModel};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use std::collections::{BTreeMap, VecDeque};
use std::io::Write;
use std::path::Path;

/// Seed of the evaluation episodes of a run with master seed `seed` (never a training seed:
/// training episodes come from [`collection_seed`]).
pub fn eval_seed(seed: u64) -> u64 {
    episode_seed(seed ^ 0xE7A1_5EED, usize::MAX, 0)
}

/// Seeds of the episodes [`AgentTrainer::evaluate`] runs for master seed `seed`: env `i` of
/// its `VecEnv` starts from `episode_seed(eval_seed(seed), i, 0)`. An `Env` reset with seed
/// `i` of this list starts the same episode (the experiment runner replays them with random
/// walk to calibrate the learning curves).
pub fn eval_episode_seeds(seed: u64, episodes: usize) -> Vec<u64> {
    let s = eval_seed(seed);
    (0..episodes.max(1))
        .map(|i| episode_seed(s, i, 0))
        .collect()
}

/// Seed the collector restarts from after `env_steps` steps.
pub fn collection_seed(seed: u64, env_steps: u64) -> u64 {
    episode_seed(seed, 0x7A11, env_steps)
}

/// Whether going from `prev` to `now` steps crossed a multiple of `every` (0: never). Keeps
/// evaluations and checkpoints at the same steps whether or not a run was resumed.
fn crossed(every: usize, prev: u64, now: u64) -> bool {
    every > 0 && now / every as u64 > prev / every as u64
}

/// What the loop reports to its caller (progress bar).
#[derive(Clone, Debug, Default)]
pub struct Progress {
    /// Counters (env steps, world-model updates, ...).
    pub counters: Counters,
    /// Behaviour updates applied.
    pub behaviour_updates: u64,
    /// Mean extrinsic return of the last (up to) 10 finished training episodes.
    pub recent_return: f64,
    /// Mean coverage of the same episodes.
    pub recent_coverage: f64,
    /// Mean of each term over the last training round.
    pub terms: BTreeMap<String, f64>,
    /// The last evaluation: (env steps, mean return, mean coverage).
    pub last_eval: Option<(u64, f64, f64)>,
}

/// A DREAMer-VXS training run.
pub struct AgentTrainer {
    /// The world model, its optimiser, the replay buffer, the RNG and the counters (its var
    /// map also holds the actor and critics).
    pub wm: WmTrainer,
    /// Actor, critic, slow critic, their optimisers and the return scale.
    pub behaviour: Behaviour,
    /// `train.carry_state`: the streams the imagination start batches come from (the
    /// world model's batches have their own, in `wm`).
    carry: Option<Carry>,
}

/// The imagination batches' streams under `train.carry_state`.
fn imag_carry(c: &Config) -> Option<Carry> {
    let rows = match c.agent.imag_batch {
        0 => c.train.batch,
        n => n,
    };
    c.train.carry_state.then(|| Carry::new(rows))
}

fn build(config: &Config, device: &Device) -> Result<(VarMap, WorldModel, Behaviour), TrainError> {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
    let model = WorldModel::new(&config.arch, &config.world_model, vb.clone())?;
    let behaviour = Behaviour::new(&config.arch, &config.agent, &varmap, vb)?
        .with_ops(crate::wm::conv_op(config.world_model.conv_op));
    Ok((varmap, model, behaviour))
}

/// Refuses a next-stage configuration that changes what the checkpoint's weights and replay
/// mean (see [`AgentTrainer::resume_with`]).
fn same_model(saved: &Config, next: &Config) -> Result<(), TrainError> {
    let strip = |c: &Config| {
        let mut w = c.world_model.clone();
        w.adam = saved.world_model.adam;
        w
    };
    let changed = [
        ("arch", saved.arch != next.arch),
        ("world_model", strip(saved) != strip(next)),
        ("replay", saved.replay != next.replay),
        ("seed", saved.seed != next.seed),
    ];
    match changed.iter().find(|(_, c)| *c) {
        Some((what, _)) => Err(TrainError::Source(format!(
            "a resumed run keeps its {what} settings (the checkpoint's weights and replay were \
             made with them); only training, agent and optimiser settings can change"
        ))),
        None => Ok(()),
    }
}

impl AgentTrainer {
    /// A fresh run: every network initialised from `config.seed`, empty replay.
    pub fn new(config: Config, device: &Device) -> Result<Self, TrainError> {
        let mut rng = seeded(config.seed);
        let (varmap, model, behaviour) = build(&config, device)?;
        he_init(&varmap, &mut rng)?;
        behaviour.after_init()?;
        let adam = Adam::new_filtered(&varmap, config.world_model.adam, is_wm)?;
        let replay = Replay::for_arch(&config.arch, config.replay.capacity);
        let wm = WmTrainer::from_parts(
            config,
            varmap,
            model,
            adam,
            replay,
            rng,
            Counters::default(),
        );
        let carry = imag_carry(&wm.config);
        Ok(Self {
            wm,
            behaviour,
            carry,
        })
    }

    /// Continues the run saved in `dir` exactly where it stopped.
    pub fn resume(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        Self::resume_with(dir, device, None)
    }

    /// [`Self::resume`] under `config` instead of the saved configuration: a next stage of
    /// the same run (learning rates, update counts, evaluations, teacher, budget). The
    /// networks, the world model's losses and the replay settings must stay as saved
    /// (`arch`, `world_model` but its optimiser, `replay`; the replay's capacity has
    /// `--replay-capacity`); the weights, optimiser moments, replay and counters carry over.
    pub fn resume_with(
        dir: &Path,
        device: &Device,
        config: Option<Config>,
    ) -> Result<Self, TrainError> {
        let ck = Checkpoint::load(dir, device)?;
        let config = match config {
            None => ck.config.clone(),
            Some(c) => {
                same_model(&ck.config, &c)?;
                c
            }
        };
        let (varmap, model, mut behaviour) = build(&config, device)?;
        ck.apply_weights(&varmap)?;
        let mut adam = Adam::new_filtered(&varmap, config.world_model.adam, is_wm)?;
        ck.apply_optim(&mut adam)?;
        ck.apply_optim_named("actor", &mut behaviour.actor_adam)?;
        ck.apply_optim_named("critic", &mut behaviour.critic_adam)?;
        behaviour.return_scale = ck
            .meta
            .extra_state
            .as_ref()
            .and_then(|v| v.get("return_scale"))
            .and_then(|v| v.as_f64())
            .ok_or_else(|| {
                TrainError::Source("checkpoint lacks the agent's return_scale".into())
            })?;
        let replay = match ck.replay {
            Some(ref r) => r.clone(),
            None => Replay::for_arch(&config.arch, config.replay.capacity),
        };
        let rng = ck.rng()?;
        let wm = WmTrainer::from_parts(config, varmap, model, adam, replay, rng, ck.meta.counters);
        let carry = imag_carry(&wm.config);
        Ok(Self {
            wm,
            behaviour,
            carry,
        })
    }

    /// Writes a checkpoint of the whole run into `dir`.
    pub fn save(&self, dir: &Path) -> Result<CheckpointMeta, TrainError> {
        self.save_to(dir, self.wm.config.replay.save_with_checkpoint)
    }

    fn save_to(&self, dir: &Path, with_replay: bool) -> Result<CheckpointMeta, TrainError> {
        let w = &self.wm;
        Ok(Checkpoint::save_with(
            dir,
            &SaveRequest {
                config: &w.config,
                varmap: &w.varmap,
                adam: &w.adam,
                replay: with_replay.then_some(&w.replay),
                counters: w.counters,
                rng: &w.rng,
            },
            &[
                ("actor", &self.behaviour.actor_adam),
                ("critic", &self.behaviour.critic_adam),
            ],
            Some(serde_json::json!({ "return_scale": self.behaviour.return_scale })),
        )?)
    }

    /// The run configuration.
    pub fn config(&self) -> &Config {
        &self.wm.config
    }

    /// Exploration noise std after `env_steps` steps (linear annealing).
    pub fn noise(&self, env_steps: u64) -> f64 {
        let a = &self.wm.config.agent;
        if a.expl_anneal_steps == 0 {
            return a.expl_noise;
        }
        let t = (env_steps as f64 / a.expl_anneal_steps as f64).min(1.0);
        a.expl_noise + (a.expl_noise_min - a.expl_noise) * t
    }

    /// Probability that an episode starting after `env_steps` steps is driven by the
    /// follower (`agent.teacher_drive`, linearly annealed).
    pub fn teacher_drive(&self, env_steps: u64) -> f64 {
        let a = &self.wm.config.agent;
        if a.teacher_drive_steps == 0 {
            return a.teacher_drive;
        }
        let t = (env_steps as f64 / a.teacher_drive_steps as f64).min(1.0);
        a.teacher_drive * (1.0 - t)
    }

    /// Imagination start states: posterior samples over a replayed batch, `[B * T]`, and,
    /// when `agent.imitation` is on, the same steps' posterior-mean states (as the robot
    /// computes them) with the map follower's normalised command for each step's observation.
    fn starts(&mut self) -> Result<(RssmState, Option<Imitation>), TrainError> {
        let c = &self.wm.config;
        let b = match c.agent.imag_batch {
            0 => c.train.batch,
            n => n,
        };
        let (len, max_range) = (c.train.seq_len, c.arch.max_range);
        let dev = self.wm.model.device().clone();
        let (batch, carried) = match self.carry.as_mut() {
            Some(carry) => {
                let (batch, s) = carry.sample(
                    &self.wm.replay,
                    &self.wm.model,
                    len,
                    max_range,
                    &mut self.wm.rng,
                    &dev,
                )?;
                (batch, Some(s))
            }
            None => (
                self.wm
                    .replay
                    .sample(b, len, max_range, &mut self.wm.rng, &dev)?,
                None,
            ),
        };
        let model = &self.wm.model;
        let embed = model.encode(&batch.obs)?;
        let imitation = if c.agent.imitation > 0.0 {
            Some(Imitation {
                states: posterior_states_from(model, &batch, &embed, carried.as_ref(), None)?.0,
                target: follower_targets(&batch.obs, &c.arch, c.agent.teacher)?,
            })
        } else {
            None
        };
        let (start, last) = posterior_states_from(
            model,
            &batch,
            &embed,
            carried.as_ref(),
            Some(&mut self.wm.rng),
        )?;
        if let Some(carry) = self.carry.as_mut() {
            carry.advance(&last);
        }
        Ok((start, imitation))
    }

    /// One training round: `updates_per_train` world-model updates, then
    /// `behaviour_updates` behaviour updates. Returns the mean of every term.
    pub fn train_round(&mut self) -> Result<BTreeMap<String, f64>, TrainError> {
        let mut sums: BTreeMap<String, (f64, usize)> = BTreeMap::new();
        let mut add = |terms: &BTreeMap<String, f64>| {
            for (k, v) in terms {
                let e = sums.entry(k.clone()).or_insert((0.0, 0));
                e.0 += v;
                e.1 += 1;
            }
        };
        let t0 = std::time::Instant::now();
        for _ in 0..self.wm.config.train.updates_per_train {
            let (batch, carried) = self.wm.sample_batch()?;
            let c = &self.wm.config;
            let ext = batch.reward.mean_all()?.to_scalar::<f32>()? as f64;
            let w = c.agent.imitation_wm;
            let target = if w > 0.0 {
                Some(follower_targets(&batch.obs, &c.arch, c.agent.teacher)?)
            } else {
                None
            };
            let actor = &self.behaviour.actor;
            // The imitation term on the world-model batch: the actor's mode at the
            // posterior-mean states (what the robot's step computes) against the
            // follower's commands.
            let imitate = |o: &crate::wm::Observed| -> candle_core::Result<Tensor> {
                let feat = Tensor::cat(&[&o.h, &o.post.mean], 2)?.flatten(0, 1)?;
                let Some(t) = target.as_ref() else {
                    candle_core::bail!("imitation_wm: no follower targets");
                };
                let mse = (actor.mode(&feat)? - t)?.sqr()?.mean_all()?;
                mse * w
            };
            let extra = target.is_some().then_some(Extra {
                name: "loss/imitation_wm",
                loss: &imitate,
            });
            if let UpdateReport::Applied {
                mut terms,
                grad_norm,
                ..
            } = self.wm.update_from(&batch, carried.as_ref(), extra)?
            {
                terms.insert("grad/world_model".into(), grad_norm);
                terms.insert("reward/extrinsic".into(), ext);
                add(&terms);
            }
        }
        let t1 = std::time::Instant::now();
        let mut skipped = 0u64;
        for _ in 0..self.wm.config.agent.behaviour_updates {
            let (start, imitation) = self.starts()?;
            match self.behaviour.update(
                &self.wm.model,
                &start,
                imitation.as_ref(),
                &mut self.wm.rng,
            )? {
                Some(t) => add(&t),
                None => skipped += 1,
            }
        }
        if skipped > 0 {
            self.wm.counters.nonfinite_skips += skipped;
        }
        let mut out: BTreeMap<String, f64> = sums
            .into_iter()
            .map(|(k, (s, n))| (k, s / n as f64))
            .collect();
        // Wall-clock seconds of the round's two phases (not part of the run's state).
        out.insert("time/world_model_s".into(), (t1 - t0).as_secs_f64());
        out.insert("time/behaviour_s".into(), t1.elapsed().as_secs_f64());
        Ok(out)
    }

    /// Evaluates the deterministic actor on `episodes` episodes from [`eval_seed`], on
    /// `pool` (a world, or a pool: each episode on the map its seed picks).
    pub fn evaluate(
        &self,
        pool: impl Into<MapPool>,
        env: EnvConfig,
        episodes: usize,
    ) -> Result<Vec<EpisodeMetrics>, TrainError> {
        evaluate(
            pool,
            env,
            &self.wm.model,
            &self.behaviour.actor,
            episodes,
            eval_seed(self.wm.config.seed),
        )
        .map_err(TrainError::Source)
    }

    /// Runs Algorithm 1 until `config.train.total_steps` environment steps on `pool` (one
    /// world, or a [`MapPool`]: training episodes and the periodic evaluations draw their
    /// maps from it by their seeds).
    /// Writes `out/log.jsonl` (one record per finished episode, training round and
    /// evaluation, and a `resume` record first when it continues a checkpoint; see
    /// [`crate::run_log`]) and checkpoints into `out/checkpoint/`; `on_progress` sees every round.
    /// Stops early, after a checkpoint, once [`crate::interrupt::requested`].
    pub fn run(
        &mut self,
        pool: impl Into<MapPool>,
        env: EnvConfig,
        out: &Path,
        mut on_progress: impl FnMut(&Progress),
    ) -> Result<(), TrainError> {
        let pool: MapPool = pool.into();
        std::fs::create_dir_all(out).map_err(TrainError::Log)?;
        let ckdir = out.join("checkpoint");
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(out.join("log.jsonl"))
            .map_err(TrainError::Log)?;
        let mut write = |v: serde_json::Value| -> Result<(), TrainError> {
            writeln!(log, "{v}").map_err(TrainError::Log)
        };
        if self.wm.counters.env_steps > 0 {
            write(crate::run_log::resume_record(self.wm.counters.env_steps))?;
        }
        let cfg = self.wm.config.clone();
        let (t, a) = (&cfg.train, &cfg.agent);
        let mut collector = Collector::new(
            &pool,
            env,
            t.envs,
            &self.wm.model,
            collection_seed(cfg.seed, self.wm.counters.env_steps),
        )
        .map_err(TrainError::Source)?
        .with_shaping(a.frontier_shaping as f32)
        .with_teacher(a.teacher);
        let mut recent: VecDeque<EpisodeMetrics> = VecDeque::new();
        let mut progress = Progress {
            counters: self.wm.counters,
            behaviour_updates: self.behaviour.actor_adam.steps(),
            ..Progress::default()
        };
        while (self.wm.counters.env_steps as usize) < t.total_steps {
            let steps = self.wm.counters.env_steps;
            let prev = steps;
            let prefill = (steps as usize) < t.prefill;
            let want = if prefill {
                (t.prefill - steps as usize).min(t.train_every.max(100))
            } else {
                t.train_every
            };
            let noise = self.noise(steps);
            collector.set_teacher_drive(self.teacher_drive(steps));
            let mode = match (prefill, a.collect_sample) {
                (true, _) => ActMode::Random,
                (false, true) => ActMode::Sample(noise),
                (false, false) => ActMode::Mode(noise),
            };
            let (eps, took, fin) = collector
                .collect(
                    want,
                    &self.wm.model,
                    &self.behaviour.actor,
                    mode,
                    &mut self.wm.rng,
                )
                .map_err(TrainError::Source)?;
            self.wm.counters.env_steps += took as u64;
            self.wm.add_episodes(eps)?;
            for f in fin {
                let m = f.metrics;
                write(serde_json::json!({
                    "kind": "episode", "env_steps": self.wm.counters.env_steps,
                    "return": m.ret, "coverage": m.coverage, "collision": m.collision,
                    "steps": m.steps, "noise": noise, "prefill": prefill,
                    "teacher": f.teacher,
                }))?;
                recent.push_back(m);
                if recent.len() > 10 {
                    recent.pop_front();
                }
            }
            if !recent.is_empty() {
                let n = recent.len() as f64;
                progress.recent_return = recent.iter().map(|m| m.ret).sum::<f64>() / n;
                progress.recent_coverage = recent.iter().map(|m| m.coverage).sum::<f64>() / n;
            }
            let steps = self.wm.counters.env_steps;
            if steps as usize >= t.prefill && self.wm.replay.steps() > 0 {
                let terms = self.train_round()?;
                let mut rec = serde_json::Map::new();
                rec.insert("kind".into(), "train".into());
                rec.insert("env_steps".into(), steps.into());
                rec.insert("updates".into(), self.wm.counters.updates.into());
                rec.insert(
                    "behaviour_updates".into(),
                    self.behaviour.actor_adam.steps().into(),
                );
                rec.insert("noise".into(), noise.into());
                for (k, v) in &terms {
                    rec.insert(k.clone(), (*v).into());
                }
                write(serde_json::Value::Object(rec))?;
                progress.terms = terms;
            }
            // An evaluation before the first update would only measure the untrained actor
            // (and could be kept as the best weights for colliding least).
            if steps as usize >= t.prefill && crossed(a.eval_every, prev, steps) {
                let ms = self.evaluate(&pool, env, a.eval_episodes)?;
                let r: Vec<f64> = ms.iter().map(|m| m.ret).collect();
                let c: Vec<f64> = ms.iter().map(|m| m.coverage).collect();
                let col = ms.iter().filter(|m| m.collision).count() as f64 / ms.len().max(1) as f64;
                let ((rm, rci), (cm, cci)) = (mean_ci95(&r), mean_ci95(&c));
                write(serde_json::json!({
                    "kind": "eval", "env_steps": steps, "return": rm, "return_ci95": rci,
                    "coverage": cm, "coverage_ci95": cci, "collision_rate": col,
                    "episodes": ms.len(),
                }))?;
                progress.last_eval = Some((steps, rm, cm));
                if a.keep_best {
                    self.keep_if_best(&out.join("best"), steps, col, rm)?;
                }
            }
            if crossed(t.checkpoint_every, prev, steps) {
                self.checkpoint(&mut collector, &ckdir)?;
            }
            progress.counters = self.wm.counters;
            progress.behaviour_updates = self.behaviour.actor_adam.steps();
            on_progress(&progress);
            if crate::interrupt::requested() {
                if !crate::interrupt::at_checkpoint() {
                    break;
                }
                if crossed(t.checkpoint_every, prev, steps) {
                    // Stopped at the scheduled checkpoint just written.
                    return Ok(());
                }
            }
        }
        self.checkpoint(&mut collector, &ckdir)?;
        Ok(())
    }

    /// Saves the weights into `dir` (no replay) when this evaluation beats the one recorded
    /// in `dir/best.json`: fewer collisions, or as few and a higher mean return. The record
    /// lives on disk, so a resumed run keeps comparing against it.
    fn keep_if_best(
        &self,
        dir: &Path,
        env_steps: u64,
        collision_rate: f64,
        ret: f64,
    ) -> Result<(), TrainError> {
        let rec = dir.join("best.json");
        let better = match std::fs::read_to_string(&rec)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        {
            Some(old) => {
                let oc = old["collision_rate"].as_f64().unwrap_or(f64::INFINITY);
                let or = old["return"].as_f64().unwrap_or(f64::NEG_INFINITY);
                collision_rate < oc || (collision_rate == oc && ret > or)
            }
            None => true,
        };
        if !better {
            return Ok(());
        }
        self.save_to(dir, false)?;
        let text = serde_json::json!({
            "env_steps": env_steps, "collision_rate": collision_rate, "return": ret,
        })
        .to_string();
        let tmp = dir.join(".best.json.tmp");
        std::fs::write(&tmp, text).map_err(TrainError::Log)?;
        std::fs::rename(&tmp, &rec).map_err(TrainError::Log)?;
        Ok(())
    }

    /// Hands the running episodes to the replay buffer, restarts collection and saves.
    fn checkpoint(&mut self, collector: &mut Collector, dir: &Path) -> Result<(), TrainError> {
        let seed = collection_seed(self.wm.config.seed, self.wm.counters.env_steps);
        let pieces = collector.restart(seed).map_err(TrainError::Source)?;
        self.wm.add_episodes(pieces)?;
        self.save(dir)?;
        Ok(())
    }
}
