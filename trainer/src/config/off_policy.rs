//! The off-policy baselines' settings (SAC, TD3; `docs/baselines.md`).

use super::from_spelling;
use serde::{Deserialize, Serialize};

/// Which off-policy baseline a run trains (`off_policy.algo`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Soft actor-critic with twin Q and automatic temperature.
    Sac,
    /// Twin delayed DDPG.
    Td3,
}

impl Algo {
    /// `sac` or `td3`: the config value and the parameter-name prefix.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Sac => "sac",
            Algo::Td3 => "td3",
        }
    }

    /// Parses `sac` / `td3`.
    pub fn parse(s: &str) -> Option<Self> {
        s.parse().ok()
    }
}

impl std::str::FromStr for Algo {
    type Err = String;
    /// The spelling of the config file, for command-line flags.
    fn from_str(s: &str) -> Result<Self, String> {
        from_spelling(s).map_err(|e| format!("baseline: {e}"))
    }
}

/// `off_policy.algo` as the config file spells it: `sac`, `td3`, or `""` (no baseline: a
/// DREAMer-VXS run).
mod algo_or_empty {
    use super::Algo;
    use serde::{de::Error, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(a: &Option<Algo>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(a.map_or("", Algo::name))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Algo>, D::Error> {
        let s = String::deserialize(d)?;
        if s.is_empty() {
            return Ok(None);
        }
        super::from_spelling::<Algo>(&s)
            .map(Some)
            .map_err(|e| D::Error::custom(format!("{e}, or \"\" (a DREAMer-VXS run)")))
    }
}

/// Off-policy baseline loop settings (SAC, TD3; `docs/baselines.md`). Defaults follow
/// Haarnoja et al. 2018 / CleanRL; the `trainer/presets/off_policy/*.toml` overlays shrink them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffPolicyConfig {
    /// Which agent the run trains: `sac` or `td3` (`None`, spelt `""`, for DREAMer-VXS runs).
    #[serde(with = "algo_or_empty")]
    pub algo: Option<Algo>,
    /// Transitions per update batch (SAC paper: 256).
    pub batch: usize,
    /// Parallel environments used for collection.
    pub envs: usize,
    /// Uniformly random actions for this many env steps before learning (CleanRL: 5000).
    pub warmup: usize,
    /// Train after every this many env steps (papers: 1).
    pub train_every: usize,
    /// Gradient updates per training round (papers: 1).
    pub updates_per_train: usize,
    /// Total env steps.
    pub total_steps: usize,
    /// Evaluate the deterministic actor every this many env steps (0: never).
    pub eval_every: usize,
    /// Episodes per evaluation (fixed seeds disjoint from training).
    pub eval_episodes: usize,
    /// Checkpoint every this many env steps (0: only at the end).
    pub checkpoint_every: usize,
    /// Hand running episodes to the replay buffer every this many transitions.
    pub chunk: usize,
    /// Stop with an error after this many consecutive non-finite updates.
    pub max_nonfinite: usize,
}

impl Default for OffPolicyConfig {
    fn default() -> Self {
        Self {
            algo: None,
            batch: 256,
            envs: 1,
            warmup: 5000,
            train_every: 1,
            updates_per_train: 1,
            total_steps: 1_000_000,
            eval_every: 10_000,
            eval_episodes: 5,
            checkpoint_every: 50_000,
            chunk: 100,
            max_nonfinite: 10,
        }
    }
}

/// SAC hyperparameters (Haarnoja et al. 2018, "SAC algorithms and applications", table 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Discount.
    pub gamma: f64,
    /// Polyak coefficient of the target critics (and target encoder).
    pub tau: f64,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic (and encoder) learning rate.
    pub critic_lr: f64,
    /// Temperature learning rate.
    pub alpha_lr: f64,
    /// Initial temperature alpha.
    pub init_alpha: f64,
    /// Entropy target; `None` means `-dim(A)` = -2.
    pub target_entropy: Option<f64>,
    /// Lower clamp of the actor's log-std (CleanRL: -5).
    pub log_std_min: f64,
    /// Upper clamp of the actor's log-std (CleanRL: 2).
    pub log_std_max: f64,
    /// Global gradient-norm clip of every optimiser (0: none, as in the paper).
    pub clip_norm: f64,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            init_alpha: 1.0,
            target_entropy: None,
            log_std_min: -5.0,
            log_std_max: 2.0,
            clip_norm: 0.0,
        }
    }
}

/// TD3 hyperparameters (Fujimoto et al. 2018, section 6 and the authors' updated code).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3Config {
    /// Discount.
    pub gamma: f64,
    /// Polyak coefficient of the targets.
    pub tau: f64,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic (and encoder) learning rate.
    pub critic_lr: f64,
    /// Actor and target updates happen every this many critic updates (d = 2).
    pub policy_delay: usize,
    /// Std of the target policy smoothing noise (0.2, normalised actions).
    pub policy_noise: f64,
    /// Clip of the smoothing noise (0.5).
    pub noise_clip: f64,
    /// Std of the Gaussian exploration noise (0.1).
    pub expl_noise: f64,
    /// Global gradient-norm clip (0: none, as in the paper).
    pub clip_norm: f64,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            policy_delay: 2,
            policy_noise: 0.2,
            noise_clip: 0.5,
            expl_noise: 0.1,
            clip_norm: 0.0,
        }
    }
}
