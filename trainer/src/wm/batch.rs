//! A batch of replayed sequences as tensors, and the observation / action normalisation.

use candle_core::Tensor;
use vxs_runtime::Arch;

/// Observation preprocessing (`docs/design.md`, REP 117): `clamp(r, 0, max) / max`; NaN
/// and -inf read 0 (too close / invalid), +inf reads 1 (no return). The runtime's
/// [`vxs_runtime::observe`], so trainer and robot cannot disagree.
pub fn preprocess_range(r: f32, max_range: f32) -> f32 {
    vxs_runtime::observe(r, max_range)
}

/// The network's input for one observation, appended to `out`: the preprocessed scan, then
/// the map features when `arch` reads them (`arch.obs_len()` values in all).
pub fn push_observation(out: &mut Vec<f32>, arch: &Arch, scan: &[f32], features: &[f32]) {
    out.extend(scan.iter().map(|&r| preprocess_range(r, arch.max_range)));
    if arch.inputs.needs_pose() {
        out.extend_from_slice(features);
    }
}

/// The current observation of every env, rows of `arch.obs_len()` values.
pub fn env_observations(envs: &[crate::sim::Env], arch: &Arch) -> Vec<f32> {
    let mut out = Vec::with_capacity(envs.len() * arch.obs_len());
    for e in envs {
        push_observation(&mut out, arch, e.obs(), e.features());
    }
    out
}

/// A robot command `[v, w]` mapped to the network's `[-1, 1]^2` (inverse of
/// `v = (a0 + 1) / 2 * v_max`, `w = a1 * w_max`), clamped; NaN maps to 0.
pub fn normalise_action(cmd: [f32; 2], arch: &Arch) -> [f32; 2] {
    let f = |x: f32| if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) };
    [f(2.0 * cmd[0] / arch.v_max - 1.0), f(cmd[1] / arch.w_max)]
}

/// `B` sequences of `T` steps. Step `t` holds the observation `o_t`, the action taken before
/// it `a_{t-1}` (zero at an episode's first step), the reward received on arriving at `o_t`,
/// whether the episode continues after `o_t` (0 on a terminal step, 1 otherwise, truncation
/// included), and whether `o_t` is the first of its episode.
#[derive(Clone, Debug)]
pub struct Batch {
    /// Observations `[B, T, arch.obs_len()]` in [0, 1]: the normalised scan, then the map
    /// features when the architecture reads them (channel-major).
    pub obs: Tensor,
    /// Normalised previous actions `[B, T, action]`.
    pub prev_action: Tensor,
    /// Rewards `[B, T]`.
    pub reward: Tensor,
    /// Continue flags `[B, T]`.
    pub cont: Tensor,
    /// Episode starts `[B, T]` (1.0 where `o_t` begins an episode).
    pub is_first: Tensor,
}

impl Batch {
    /// Number of sequences.
    pub fn batch(&self) -> usize {
        self.obs.dims()[0]
    }

    /// Steps per sequence.
    pub fn len(&self) -> usize {
        self.obs.dims()[1]
    }

    /// True when the sequences have no steps.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Steps `start..start + len` of every sequence.
    pub fn narrow(&self, start: usize, len: usize) -> candle_core::Result<Batch> {
        Ok(Batch {
            obs: self.obs.narrow(1, start, len)?,
            prev_action: self.prev_action.narrow(1, start, len)?,
            reward: self.reward.narrow(1, start, len)?,
            cont: self.cont.narrow(1, start, len)?,
            is_first: self.is_first.narrow(1, start, len)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preprocessing_follows_rep117() {
        assert_eq!(preprocess_range(f32::NAN, 5.0), 0.0);
        assert_eq!(preprocess_range(f32::NEG_INFINITY, 5.0), 0.0);
        assert_eq!(preprocess_range(f32::INFINITY, 5.0), 1.0);
        assert_eq!(preprocess_range(2.5, 5.0), 0.5);
        assert_eq!(preprocess_range(-1.0, 5.0), 0.0);
    }

    #[test]
    fn action_normalisation_inverts_the_command_map() {
        let a = Arch::PAPER;
        assert_eq!(normalise_action([0.0, -1.0], &a), [-1.0, -1.0]);
        assert_eq!(normalise_action([0.5, 1.0], &a), [1.0, 1.0]);
        assert_eq!(normalise_action([0.25, 0.0], &a), [0.0, 0.0]);
        assert_eq!(normalise_action([9.0, f32::NAN], &a), [1.0, 0.0]);
    }
}
