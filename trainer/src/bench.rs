//! Training throughput: seconds per world-model update (by phase) and per behaviour update
//! on synthetic room data, for `vxs bench train` and the criterion benches.

use crate::agent::starts::posterior_starts;
use crate::agent::AgentTrainer;
use crate::config::Config;
use crate::rng::{seeded, Rng};
use crate::wm::synthetic::SyntheticRoom;
use crate::wm::{RssmState, WmTrainer};
use candle_core::Device;
use std::time::Instant;

/// Seconds spent per update in each phase.
#[derive(Clone, Copy, Debug, Default)]
pub struct UpdateTiming {
    /// Sampling the batch from the replay buffer.
    pub sample_s: f64,
    /// The loss (encoder, RSSM over the sequence, decoder, heads).
    pub forward_s: f64,
    /// `backward()`.
    pub backward_s: f64,
    /// Gradient norm, clipping and the Adam step.
    pub optim_s: f64,
}

impl UpdateTiming {
    /// Whole update.
    pub fn total(&self) -> f64 {
        self.sample_s + self.forward_s + self.backward_s + self.optim_s
    }
}

/// The `preset` with batches of `batch x len` and room for the synthetic episodes.
fn bench_config(preset: &str, batch: usize, len: usize) -> Result<Config, String> {
    let mut cfg = Config::preset(preset).map_err(|e| e.to_string())?;
    cfg.train.batch = batch;
    cfg.train.seq_len = len;
    cfg.replay.capacity = cfg.replay.capacity.max(20 * 300);
    Ok(cfg)
}

/// Fills the replay buffer with 20 synthetic room episodes of at least `len + 10` steps.
fn add_synthetic(trainer: &mut WmTrainer, len: usize) -> Result<(), String> {
    let mut room = SyntheticRoom::new(trainer.config.arch, 8.0, 6.0);
    room.max_steps = room.max_steps.max(len + 10);
    let mut rng = seeded(1);
    let eps = (0..20).map(|_| room.episode(&mut rng)).collect();
    trainer.add_episodes(eps).map_err(|e| e.to_string())
}

/// A world-model trainer on synthetic room data, ready to time updates of one batch shape.
pub struct WmBench {
    trainer: WmTrainer,
    batch: usize,
    len: usize,
}

impl WmBench {
    /// The `preset`'s model with `world_model.conv_op = conv_op`, batches of `batch x len`.
    pub fn new(preset: &str, conv_op: &str, batch: usize, len: usize) -> Result<Self, String> {
        let mut cfg = bench_config(preset, batch, len)?;
        cfg.world_model.conv_op = conv_op.parse()?;
        let mut trainer = WmTrainer::new(cfg, &Device::Cpu).map_err(|e| e.to_string())?;
        add_synthetic(&mut trainer, len)?;
        Ok(Self {
            trainer,
            batch,
            len,
        })
    }

    /// One update (sample, loss, backward, clipped Adam), timed by phase; returns the
    /// timing and the total loss.
    pub fn update(&mut self) -> Result<(UpdateTiming, f64), String> {
        let s = |e: candle_core::Error| e.to_string();
        let tr = &mut self.trainer;
        let max_range = tr.config.arch.max_range;
        let t0 = Instant::now();
        let b = tr
            .replay
            .sample(self.batch, self.len, max_range, &mut tr.rng, &Device::Cpu)
            .map_err(|e| e.to_string())?;
        let t1 = Instant::now();
        let out = tr.model.loss(&b, Some(&mut tr.rng)).map_err(s)?;
        let t2 = Instant::now();
        let grads = out.total.backward().map_err(s)?;
        let t3 = Instant::now();
        tr.adam.step(&grads).map_err(s)?;
        let t4 = Instant::now();
        let timing = UpdateTiming {
            sample_s: (t1 - t0).as_secs_f64(),
            forward_s: (t2 - t1).as_secs_f64(),
            backward_s: (t3 - t2).as_secs_f64(),
            optim_s: (t4 - t3).as_secs_f64(),
        };
        Ok((timing, out.terms["loss/total"]))
    }
}

/// Times `reps` world-model updates of `batch x len` (after one untimed warm-up update).
/// Returns the mean per update and the last update's total loss.
pub fn time_wm_updates(
    preset: &str,
    conv_op: &str,
    batch: usize,
    len: usize,
    reps: usize,
) -> Result<(UpdateTiming, f64), String> {
    let mut bench = WmBench::new(preset, conv_op, batch, len)?;
    let (_, mut loss) = bench.update()?;
    let mut acc = UpdateTiming::default();
    for _ in 0..reps {
        let (t, l) = bench.update()?;
        acc.sample_s += t.sample_s;
        acc.forward_s += t.forward_s;
        acc.backward_s += t.backward_s;
        acc.optim_s += t.optim_s;
        loss = l;
    }
    let n = reps.max(1) as f64;
    Ok((
        UpdateTiming {
            sample_s: acc.sample_s / n,
            forward_s: acc.forward_s / n,
            backward_s: acc.backward_s / n,
            optim_s: acc.optim_s / n,
        },
        loss,
    ))
}

/// An agent of `preset` with a synthetic replay buffer, the posterior states of one
/// replayed `batch x len` batch to imagine from, and the generator after them.
fn behaviour_setup(
    preset: &str,
    batch: usize,
    len: usize,
) -> Result<(AgentTrainer, RssmState, Rng), String> {
    let cfg = bench_config(preset, batch, len)?;
    let dev = Device::Cpu;
    let mut t = AgentTrainer::new(cfg.clone(), &dev).map_err(|e| e.to_string())?;
    add_synthetic(&mut t.wm, len)?;
    let mut rng = seeded(1);
    let b =
        t.wm.replay
            .sample(batch, len, cfg.arch.max_range, &mut rng, &dev)
            .map_err(|e| e.to_string())?;
    let start = posterior_starts(&t.wm.model, b, &mut rng).map_err(|e| e.to_string())?;
    Ok((t, start, rng))
}

/// Times `reps` behaviour updates (imagination over `horizon` steps from the posterior
/// states of one replayed `batch x len` batch, lambda-returns, actor and critic steps) after
/// one warm-up. Returns seconds per update and the number of start states.
pub fn time_behaviour_updates(
    preset: &str,
    batch: usize,
    len: usize,
    reps: usize,
) -> Result<(f64, usize), String> {
    let s = |e: candle_core::Error| e.to_string();
    let (mut t, start, mut rng) = behaviour_setup(preset, batch, len)?;
    let n = start.h.dim(0).map_err(s)?;
    let mut total = 0.0;
    for k in 0..=reps {
        let t0 = Instant::now();
        t.behaviour
            .update(&t.wm.model, &start, None, &mut rng)
            .map_err(s)?
            .ok_or("behaviour update was not finite")?;
        if k > 0 {
            total += t0.elapsed().as_secs_f64();
        }
    }
    Ok((total / reps.max(1) as f64, n))
}

/// Seconds per behaviour-loss forward (imagination, heads, lambda-returns) and per backward
/// of both losses, measured apart from [`time_behaviour_updates`] on the same start states
/// (no optimiser step, so every repetition sees the same weights).
pub fn time_behaviour_phases(
    preset: &str,
    batch: usize,
    len: usize,
    reps: usize,
) -> Result<(f64, f64), String> {
    let s = |e: candle_core::Error| e.to_string();
    let (t, start, mut rng) = behaviour_setup(preset, batch, len)?;
    let (mut fwd, mut bwd) = (0.0, 0.0);
    for k in 0..=reps {
        let t0 = Instant::now();
        let l = t
            .behaviour
            .losses(&t.wm.model, &start, None, &mut rng)
            .map_err(s)?;
        let t1 = Instant::now();
        l.actor.backward().map_err(s)?;
        l.critic.backward().map_err(s)?;
        if k > 0 {
            fwd += (t1 - t0).as_secs_f64();
            bwd += t1.elapsed().as_secs_f64();
        }
    }
    let n = reps.max(1) as f64;
    Ok((fwd / n, bwd / n))
}
