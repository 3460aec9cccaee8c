//! Off-policy baselines on the same observations and network sizes as DREAMer-VXS
//! (docs/design.md §7, `docs/baselines.md`): SAC (Haarnoja et al. 2018) and TD3 (Fujimoto et
//! al. 2018), each one readable file, sharing the conv [`Encoder`](crate::wm::Encoder), the
//! critic [`QNet`], the replay buffer and the [`OffPolicyTrainer`] loop.
//!
//! Both agents learn the encoder through the critic loss only; the actor reads the
//! embedding detached (SAC-AE, Yarats et al. 2019; DrQ), because an actor gradient through a
//! shared encoder destabilises pixel-based SAC.

pub mod qnet;
pub mod sac;
pub mod td3;
pub mod train;

pub use crate::config::Algo;
pub use qnet::QNet;
pub use sac::{Sac, SacActor};
pub use td3::{Td3, Td3Actor};
pub use train::{OffPolicyTrainer, Progress};

use crate::wm::Batch;
use candle_core::{IndexOp, Result, Tensor};
use candle_nn::VarMap;
use std::collections::BTreeMap;
use std::path::Path;

/// The off-policy overlay applied on top of preset `name` (`trainer/presets/off_policy/`).
pub fn preset_overlay(name: &str) -> Option<&'static str> {
    Some(match name {
        "paper" => include_str!("../../presets/off_policy/paper.toml"),
        "cpu" => include_str!("../../presets/off_policy/cpu.toml"),
        "quick" => include_str!("../../presets/off_policy/quick.toml"),
        "explorer" => include_str!("../../presets/off_policy/explorer.toml"),
        "debug" => include_str!("../../presets/off_policy/debug.toml"),
        _ => return None,
    })
}

/// Resolves preset `preset` (paper, cpu, quick, debug) plus its off-policy overlay
/// (`trainer/presets/off_policy/PRESET.toml`) plus an optional user TOML overlay.
pub fn resolve_config(
    preset: &str,
    user: Option<&str>,
) -> std::result::Result<crate::config::Config, crate::config::ConfigError> {
    let mut overlays = vec![];
    if let Some(o) = preset_overlay(preset) {
        overlays.push(("off-policy preset", o));
    }
    if let Some(u) = user {
        overlays.push(("--config", u));
    }
    crate::config::Config::resolve(preset, &overlays)
}

/// Which baseline saved the checkpoint in `dir` (or `dir/checkpoint`), from its
/// `config.toml` (`off_policy.algo`); `None` for a DREAMer-VXS checkpoint or no checkpoint.
/// Cheap: reads one small text file.
pub fn detect(dir: &Path) -> Option<Algo> {
    let cdir = crate::checkpoint::checkpoint_dir(dir);
    let text = std::fs::read_to_string(cdir.join("config.toml")).ok()?;
    let cfg = crate::config::Config::from_toml(&text).ok()?;
    cfg.off_policy.algo
}

/// One batch of transitions `o -> o'` cut from a replayed batch of length-2 sequences.
#[derive(Clone, Debug)]
pub struct Transitions {
    /// `o` `[B, beams]`.
    pub obs: Tensor,
    /// Normalised action taken at `o` `[B, 2]`.
    pub action: Tensor,
    /// Reward on arriving at `o'` `[B]`.
    pub reward: Tensor,
    /// `o'` `[B, beams]`.
    pub next_obs: Tensor,
    /// 0 where `o'` is terminal (collision), else 1 (truncation bootstraps) `[B]`.
    pub cont: Tensor,
    /// 1 for a real transition, 0 where the pair straddles two stored episodes `[B]`.
    pub mask: Tensor,
    /// Number of real transitions (sum of `mask`, at least 1).
    pub valid: f64,
}

impl Transitions {
    /// Cuts `[B, 2, ...]` sequences into transitions. Step 1 of a sequence that starts a new
    /// episode (`is_first`) does not follow step 0, so that pair is masked out.
    pub fn from_batch(b: &Batch) -> Result<Self> {
        if b.len() != 2 {
            candle_core::bail!("transitions need sequences of 2 steps, got {}", b.len());
        }
        let mask = (1.0 - b.is_first.i((.., 1))?)?;
        let valid = mask.sum_all()?.to_scalar::<f32>()? as f64;
        Ok(Self {
            obs: b.obs.i((.., 0))?.contiguous()?,
            action: b.prev_action.i((.., 1))?.contiguous()?,
            reward: b.reward.i((.., 1))?.contiguous()?,
            next_obs: b.obs.i((.., 1))?.contiguous()?,
            cont: b.cont.i((.., 1))?.contiguous()?,
            mask,
            valid: valid.max(1.0),
        })
    }

    /// Mean of `x [B]` over the real transitions.
    pub fn masked_mean(&self, x: &Tensor) -> Result<Tensor> {
        (x * &self.mask)?.sum_all()? / self.valid
    }
}

/// An Adam over the parameters whose names start with one of `prefixes`, with learning rate
/// `lr` and gradient-norm clip `clip` (SAC's and TD3's optimisers).
pub fn adam(varmap: &VarMap, lr: f64, clip: f64, prefixes: &[&str]) -> Result<crate::nn::Adam> {
    let cfg = crate::nn::AdamConfig {
        lr,
        clip_norm: clip,
        ..crate::nn::AdamConfig::default()
    };
    let owned: Vec<String> = prefixes.iter().map(|p| p.to_string()).collect();
    crate::nn::Adam::new_filtered(varmap, cfg, move |n| owned.iter().any(|p| n.starts_with(p)))
}

/// `target = tau * online + (1 - tau) * target` for every variable named `online.*` in
/// `varmap`, its target being `target.*` (`tau = 1` copies).
pub fn polyak(varmap: &VarMap, online: &str, target: &str, tau: f64) -> Result<()> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::msg("poisoned varmap"))?;
    let mut n = 0;
    for (name, var) in data.iter() {
        let Some(rest) = name.strip_prefix(&format!("{online}.")) else {
            continue;
        };
        let key = format!("{target}.{rest}");
        let t = data
            .get(&key)
            .ok_or_else(|| candle_core::Error::msg(format!("no target `{key}` for `{name}`")))?;
        let new = if tau >= 1.0 {
            var.as_tensor().detach()
        } else {
            ((var.as_tensor().detach() * tau)? + (t.as_tensor().detach() * (1.0 - tau))?)?
        };
        t.set(&new)?;
        n += 1;
    }
    if n == 0 {
        candle_core::bail!("no parameters under `{online}`");
    }
    Ok(())
}

/// A loss report: named terms (`loss/critic`, `loss/actor`, ...) of one update.
pub type Terms = BTreeMap<String, f64>;

/// What an agent's update did.
#[derive(Clone, Debug, PartialEq)]
pub enum Update {
    /// Weights changed; the named terms were measured before the step.
    Applied(Terms),
    /// A loss or gradient was NaN/inf: nothing changed.
    Skipped,
}

pub(crate) fn scalar(t: &Tensor) -> Result<f64> {
    t.to_dtype(candle_core::DType::F64)?.to_scalar::<f64>()
}

/// What the training loop needs from an agent.
pub trait Agent: Send {
    /// One gradient update on `t`.
    fn update(&mut self, t: &Transitions, rng: &mut crate::rng::Rng) -> Result<Update>;
    /// Exploration actions `[N, 2]` in `[-1, 1]` for normalised scans `obs [N, beams]`.
    fn explore(&self, obs: &Tensor, rng: &mut crate::rng::Rng) -> Result<Tensor>;
    /// Deterministic actions `[N, 2]` (evaluation, deployment).
    fn act(&self, obs: &Tensor) -> Result<Tensor>;
    /// The critic's optimiser and the others by name, for checkpoints.
    fn optimisers(&self) -> (&crate::nn::Adam, Vec<(&'static str, &crate::nn::Adam)>);
    /// Restores every optimiser from a checkpoint.
    fn load_optimisers(
        &mut self,
        ck: &crate::checkpoint::Checkpoint,
    ) -> std::result::Result<(), crate::checkpoint::CheckpointError>;
}

/// `x` as a `[N, 2]` host array of actions.
pub(crate) fn rows2(x: &Tensor) -> Result<Vec<[f32; 2]>> {
    let v: Vec<Vec<f32>> = x.to_vec2()?;
    Ok(v.into_iter().map(|r| [r[0], r[1]]).collect())
}
