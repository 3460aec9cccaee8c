//! World-model training as a library: the state of a run, one update, collection rounds,
//! checkpoints and `--resume`.
//!
//! Data comes from any [`TransitionSource`] (the simulator's vector of environments driven by
//! a policy, or synthetic data in tests), so the loop does not depend on the simulator.

use super::carry::Carry;
use super::world_model::{WorldModel, WM_PREFIXES};
use super::{Batch, RssmState};
use crate::checkpoint::{Checkpoint, CheckpointError, CheckpointMeta, Counters, SaveRequest};
use crate::config::Config;
use crate::nn::{Adam, StepOutcome};
use crate::replay::{Episode, Replay, ReplayError};
use crate::rng::{seeded, Rng};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// A term of the observed states added to the world-model loss ([`WmTrainer::update_from`]).
pub type ExtraLoss<'a> = dyn Fn(&super::Observed) -> candle_core::Result<candle_core::Tensor> + 'a;

/// A named [`ExtraLoss`]: its value is reported as the loss term `name` (e.g.
/// `loss/imitation_wm`).
pub struct Extra<'a> {
    /// Name of the reported term.
    pub name: &'a str,
    /// The term.
    pub loss: &'a ExtraLoss<'a>,
}

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The loss or gradients were not finite too many times in a row.
    #[error("{0} consecutive updates had a non-finite loss or gradient; stopping (lower the learning rate or check the data)")]
    NonFinite(usize),
    /// Checkpoint I/O.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// Replay buffer.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// The data source failed.
    #[error("data collection failed: {0}")]
    Source(String),
    /// Writing the metrics log.
    #[error("metrics log: {0}")]
    Log(std::io::Error),
    /// Tensor operations.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// What one update did.
#[derive(Clone, Debug, PartialEq)]
pub enum UpdateReport {
    /// The weights changed.
    Applied {
        /// Named loss terms (see [`super::LossOutput::terms`]).
        terms: BTreeMap<String, f64>,
        /// Gradient norm before clipping.
        grad_norm: f64,
        /// Whether clipping scaled the gradient.
        clipped: bool,
    },
    /// The loss or gradient was NaN/inf: nothing changed.
    Skipped,
}

/// Produces experience for the replay buffer.
pub trait TransitionSource {
    /// Advances by about `steps` environment steps in total and returns the episodes that
    /// finished meanwhile (unfinished ones are kept for later calls) and the number of steps
    /// actually taken.
    fn collect(&mut self, steps: usize, rng: &mut Rng) -> Result<(Vec<Episode>, usize), String>;
}

/// A world-model training run.
pub struct WmTrainer {
    /// The resolved configuration.
    pub config: Config,
    /// All parameters.
    pub varmap: VarMap,
    /// The model.
    pub model: WorldModel,
    /// Its optimiser.
    pub adam: Adam,
    /// Experience.
    pub replay: Replay,
    /// The run's RNG (weight init, sampling, latent noise).
    pub rng: Rng,
    /// Progress counters.
    pub counters: Counters,
    streak: usize,
    /// `train.carry_state`: the streams the world-model batches come from.
    carry: Option<Carry>,
}

/// The streams of `train.carry_state` (none when it is off). A resumed run starts new
/// streams: the carried states are not part of the checkpoint.
fn carry_for(config: &Config) -> Option<Carry> {
    config
        .train
        .carry_state
        .then(|| Carry::new(config.train.batch))
}

/// Whether a parameter belongs to the world model (see [`WM_PREFIXES`]).
pub fn is_wm(name: &str) -> bool {
    WM_PREFIXES.iter().any(|p| name.starts_with(p))
}

impl WmTrainer {
    /// A fresh run: model initialised from `config.seed`, empty replay.
    pub fn new(config: Config, device: &Device) -> Result<Self, TrainError> {
        let mut rng = seeded(config.seed);
        let (varmap, model) =
            WorldModel::build(&config.arch, &config.world_model, device, &mut rng)?;
        let adam = Adam::new_filtered(&varmap, config.world_model.adam, is_wm)?;
        let replay = Replay::for_arch(&config.arch, config.replay.capacity);
        Ok(Self {
            carry: carry_for(&config),
            config,
            varmap,
            model,
            adam,
            replay,
            rng,
            counters: Counters::default(),
            streak: 0,
        })
    }

    /// A run from its parts (e.g. a var map that also holds the agent's networks, with
    /// `adam` over the world model's parameters only).
    pub fn from_parts(
        config: Config,
        varmap: VarMap,
        model: WorldModel,
        adam: Adam,
        replay: Replay,
        rng: Rng,
        counters: Counters,
    ) -> Self {
        Self {
            carry: carry_for(&config),
            config,
            varmap,
            model,
            adam,
            replay,
            rng,
            counters,
            streak: 0,
        }
    }

    /// Continues the run saved in `dir` exactly where it stopped.
    pub fn resume(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        let ck = Checkpoint::load(dir, device)?;
        let config = ck.config.clone();
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
        let model = WorldModel::new(&config.arch, &config.world_model, vb)?;
        ck.apply_weights(&varmap)?;
        let mut adam = Adam::new_filtered(&varmap, config.world_model.adam, is_wm)?;
        ck.apply_optim(&mut adam)?;
        let replay = match ck.replay {
            Some(ref r) => r.clone(),
            None => Replay::for_arch(&config.arch, config.replay.capacity),
        };
        let rng = ck.rng()?;
        Ok(Self {
            carry: carry_for(&config),
            config,
            varmap,
            model,
            adam,
            replay,
            rng,
            counters: ck.meta.counters,
            streak: 0,
        })
    }

    /// Writes a checkpoint of the whole run into `dir`.
    pub fn save(&self, dir: &Path) -> Result<CheckpointMeta, TrainError> {
        let replay = self
            .config
            .replay
            .save_with_checkpoint
            .then_some(&self.replay);
        Ok(Checkpoint::save(
            dir,
            &SaveRequest {
                config: &self.config,
                varmap: &self.varmap,
                adam: &self.adam,
                replay,
                counters: self.counters,
                rng: &self.rng,
            },
        )?)
    }

    /// One update on `batch`. A non-finite loss or gradient skips the update (counted); too
    /// many in a row is an error.
    pub fn update_on(&mut self, batch: &Batch) -> Result<UpdateReport, TrainError> {
        self.update_from(batch, None, None)
    }

    /// The next training batch: from the carry's streams with the state to start it from
    /// when `train.carry_state` is on, else sampled afresh (and `None`).
    pub fn sample_batch(&mut self) -> Result<(Batch, Option<RssmState>), TrainError> {
        let t = &self.config.train;
        let (len, max_range) = (t.seq_len, self.config.arch.max_range);
        let dev = self.model.device().clone();
        Ok(match self.carry.as_mut() {
            Some(c) => {
                let (b, s) = c.sample(
                    &self.replay,
                    &self.model,
                    len,
                    max_range,
                    &mut self.rng,
                    &dev,
                )?;
                (b, Some(s))
            }
            None => (
                self.replay
                    .sample(t.batch, len, max_range, &mut self.rng, &dev)?,
                None,
            ),
        })
    }

    /// [`Self::update_on`] on a batch of [`Self::sample_batch`] from its `start` state, with
    /// `extra` added to the loss (gradients from it step the world model's weights only).
    /// With a start the carry keeps the state after the batch's last step for the next one.
    pub fn update_from(
        &mut self,
        batch: &Batch,
        start: Option<&RssmState>,
        extra: Option<Extra<'_>>,
    ) -> Result<UpdateReport, TrainError> {
        let mut out = self.model.loss_from(batch, start, Some(&mut self.rng))?;
        if let (Some(_), Some(c)) = (start, self.carry.as_mut()) {
            c.advance(&out.observed.last);
        }
        if let Some(x) = extra {
            let e = (x.loss)(&out.observed)?;
            out.terms
                .insert(x.name.to_string(), e.to_scalar::<f32>()? as f64);
            out.total = (&out.total + e)?;
        }
        let total = out.total.to_scalar::<f32>()? as f64;
        let outcome = if total.is_finite() {
            let grads = out.total.backward()?;
            self.adam.step(&grads)?
        } else {
            StepOutcome::NonFinite
        };
        match outcome {
            StepOutcome::Updated { grad_norm, clipped } => {
                self.streak = 0;
                self.counters.updates += 1;
                Ok(UpdateReport::Applied {
                    terms: out.terms,
                    grad_norm,
                    clipped,
                })
            }
            StepOutcome::NonFinite => {
                self.streak += 1;
                self.counters.nonfinite_skips += 1;
                if self.streak >= self.config.train.max_nonfinite.max(1) {
                    return Err(TrainError::NonFinite(self.streak));
                }
                Ok(UpdateReport::Skipped)
            }
        }
    }

    /// One update on a batch sampled from the replay buffer.
    pub fn update(&mut self) -> Result<UpdateReport, TrainError> {
        let (batch, start) = self.sample_batch()?;
        self.update_from(&batch, start.as_ref(), None)
    }

    /// Adds finished episodes to the replay buffer.
    pub fn add_episodes(&mut self, eps: Vec<Episode>) -> Result<(), TrainError> {
        for e in eps {
            self.counters.episodes += 1;
            self.replay.add(e)?;
        }
        Ok(())
    }

    /// Runs collection and training until `config.train.total_steps` environment steps:
    /// prefill, then every `train_every` steps `updates_per_train` updates. Each applied
    /// update appends one JSON line to `out/metrics.jsonl`; checkpoints go to `out` every
    /// `checkpoint_every` steps and at the end. `on_update` sees every report.
    pub fn run(
        &mut self,
        source: &mut dyn TransitionSource,
        out: &Path,
        mut on_update: impl FnMut(&Counters, &UpdateReport),
    ) -> Result<(), TrainError> {
        std::fs::create_dir_all(out).map_err(TrainError::Log)?;
        let mut log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(out.join("metrics.jsonl"))
            .map_err(TrainError::Log)?;
        let t = self.config.train.clone();
        let mut last_ck = self.counters.env_steps;
        while (self.counters.env_steps as usize) < t.total_steps {
            let want = if (self.counters.env_steps as usize) < t.prefill {
                t.prefill
            } else {
                t.train_every
            };
            let (eps, took) = source
                .collect(want, &mut self.rng)
                .map_err(TrainError::Source)?;
            self.counters.env_steps += took as u64;
            self.add_episodes(eps)?;
            if took == 0 && self.replay.steps() == 0 {
                return Err(TrainError::Source("the source produced no steps".into()));
            }
            if (self.counters.env_steps as usize) >= t.prefill && self.replay.steps() > 0 {
                for _ in 0..t.updates_per_train {
                    let rep = self.update()?;
                    if let UpdateReport::Applied {
                        terms, grad_norm, ..
                    } = &rep
                    {
                        let mut rec = serde_json::Map::new();
                        rec.insert("update".into(), self.counters.updates.into());
                        rec.insert("env_steps".into(), self.counters.env_steps.into());
                        rec.insert("grad_norm".into(), (*grad_norm).into());
                        for (k, v) in terms {
                            rec.insert(k.clone(), (*v).into());
                        }
                        writeln!(log, "{}", serde_json::Value::Object(rec))
                            .map_err(TrainError::Log)?;
                    }
                    on_update(&self.counters, &rep);
                }
            }
            if t.checkpoint_every > 0
                && self.counters.env_steps - last_ck >= t.checkpoint_every as u64
            {
                self.save(out)?;
                last_ck = self.counters.env_steps;
            }
        }
        self.save(out)?;
        Ok(())
    }
}
