//! Imagination start states on a replayed batch, and the scripted follower's commands for
//! the same steps (the imitation targets, `AgentConfig::imitation`).

use crate::config::Steering;
use crate::policy::map_follower::steer_from_observation;
use crate::rng::Rng;
use crate::wm::{RssmState, WorldModel};
use candle_core::Tensor;
use vxs_runtime::Arch;

/// Imagination start states: the posterior states (sampled z) of every step of `batch`,
/// flattened to `[B * T]`, gradients cut.
pub fn posterior_starts(
    model: &WorldModel,
    batch: crate::wm::Batch,
    rng: &mut Rng,
) -> candle_core::Result<RssmState> {
    let embed = model.encode(&batch.obs)?;
    posterior_states(model, &batch, &embed, Some(rng))
}

/// The posterior states of every step of `batch`, `[B * T]`, gradients cut: z sampled with
/// `rng`, or the posterior means (what the robot's step computes) without one. `embed` is
/// `model.encode(&batch.obs)`, so a caller that needs both kinds encodes once.
pub fn posterior_states(
    model: &WorldModel,
    batch: &crate::wm::Batch,
    embed: &Tensor,
    rng: Option<&mut Rng>,
) -> candle_core::Result<RssmState> {
    Ok(posterior_states_from(model, batch, embed, None, rng)?.0)
}

/// [`posterior_states`] from `start` (the state carried from the previous chunk of each
/// row, see [`crate::wm::carry`]; `None`: h = 0 at every row's first step), and the
/// state after the last step.
pub fn posterior_states_from(
    model: &WorldModel,
    batch: &crate::wm::Batch,
    embed: &Tensor,
    start: Option<&RssmState>,
    rng: Option<&mut Rng>,
) -> candle_core::Result<(RssmState, RssmState)> {
    let (start, reset) = match start {
        Some(s) => (s.clone(), batch.is_first.clone()),
        None => (model.initial(batch.batch())?, model.reset_mask(batch)?),
    };
    let obs = model
        .rssm()
        .observe(&start, embed, &batch.prev_action, &reset, rng)?;
    let states = RssmState {
        h: obs.h.flatten(0, 1)?,
        z: obs.z.flatten(0, 1)?,
    };
    Ok((states.detach(), obs.last.detach()))
}

/// The map follower's normalised command for every observation of `obs [B, T, obs_len]`,
/// `[B * T, action]` in the order of [`posterior_starts`] (`AgentConfig::imitation`).
pub fn follower_targets(
    obs: &Tensor,
    arch: &Arch,
    steering: Steering,
) -> candle_core::Result<Tensor> {
    let (b, t, len) = obs.dims3()?;
    let flat: Vec<f32> = obs.flatten_all()?.to_vec1()?;
    let mut out = Vec::with_capacity(b * t * 2);
    for row in flat.chunks_exact(len.max(1)) {
        let cmd = steer_from_observation(steering, row, arch.max_range);
        out.extend(crate::wm::normalise_action(cmd, arch));
    }
    Tensor::from_vec(out, (b * t, 2), obs.device())
}
