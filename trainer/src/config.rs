//! Run configuration: one defaults struct, presets as TOML overlays on it.
//!
//! [`Config::default`] is the paper's setting. A preset (`trainer/presets/NAME.toml`, compiled
//! into the binary) lists only the keys it changes; [`Config::resolve`] merges it, then any
//! user overlays, over the defaults table by table, and rejects unknown keys. The resolved
//! config is what every run saves next to its checkpoint.

use crate::nn::AdamConfig;
pub use crate::policy::map_follower::Steering;
use serde::{Deserialize, Serialize};
use vxs_runtime::Arch;

mod off_policy;

pub use off_policy::{Algo, OffPolicyConfig, SacConfig, Td3Config};

/// Names of the built-in presets.
pub const PRESETS: [&str; 5] = ["paper", "cpu", "quick", "explorer", "debug"];

fn preset_text(name: &str) -> Option<&'static str> {
    Some(match name {
        "paper" => include_str!("../presets/paper.toml"),
        "cpu" => include_str!("../presets/cpu.toml"),
        "quick" => include_str!("../presets/quick.toml"),
        "explorer" => include_str!("../presets/explorer.toml"),
        "debug" => include_str!("../presets/debug.toml"),
        _ => return None,
    })
}

/// Why a configuration cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The preset name is not one of [`PRESETS`].
    #[error("unknown preset `{0}` (known: paper, cpu, quick, explorer, debug)")]
    UnknownPreset(String),
    /// An overlay is not valid TOML.
    #[error("config overlay `{what}` is not valid TOML: {source}")]
    Parse {
        /// Which overlay.
        what: String,
        /// The parser's message.
        source: toml::de::Error,
    },
    /// The merged table does not describe a [`Config`] (unknown key, wrong type).
    #[error("invalid config: {0}")]
    Invalid(String),
    /// A value is out of range.
    #[error("invalid config value: {0}")]
    Value(String),
}

/// World-model loss and ablation settings (docs/design.md §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldModelConfig {
    /// Weight of the KL term (paper: 1.5; the "beta = 1" ablation sets 1).
    pub beta: f64,
    /// KL below this many nats per step is not penalised (max(free_nats, KL) per step).
    pub free_nats: f64,
    /// Weight of the reward loss.
    pub lambda_r: f64,
    /// Weight of the continue (discount) loss.
    pub lambda_d: f64,
    /// Curiosity weight alpha: the reward head learns `r + alpha * f(KL(q_t || p_t))`.
    pub curiosity_alpha: f64,
    /// The `f` above: `linear` (the paper, f(k) = k) or `log1p` (f(k) = ln(1 + k)). The
    /// paper-size model starts with KLs of 1e3 nats, and with `linear` the reward head chases
    /// targets of hundreds per step until the world model diverges (docs/agent.md); `log1p`
    /// keeps the bonus within a few units of the extrinsic reward while keeping its order.
    pub curiosity_scale: CuriosityScale,
    /// Ablation "deterministic model (no z)": z is the mean, std fixed at 1.
    pub deterministic: bool,
    /// Ablation "no recurrent state (no h)": h_t = MLP(z_{t-1}, a_{t-1}) instead of the GRU.
    pub no_recurrent: bool,
    /// Implementation of the circular convolution: `fast` (faer-backed CustomOp, the
    /// default) or `plain` (candle ops, the reference; about 2x slower).
    pub conv_op: ConvOp,
    /// Optimiser of the world model (paper: lr 3e-4, clip 100).
    pub adam: AdamConfig,
}

impl Default for WorldModelConfig {
    fn default() -> Self {
        Self {
            beta: 1.5,
            free_nats: 1.0,
            lambda_r: 1.0,
            lambda_d: 1.0,
            curiosity_alpha: 0.5,
            curiosity_scale: CuriosityScale::Linear,
            deterministic: false,
            no_recurrent: false,
            conv_op: ConvOp::Fast,
            adam: AdamConfig::default(),
        }
    }
}

/// The curiosity bonus's `f` (`world_model.curiosity_scale`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CuriosityScale {
    /// `f(k) = k` (the paper).
    #[default]
    Linear,
    /// `f(k) = ln(1 + k)`.
    Log1p,
}

/// Implementation of the world model's hot ops (`world_model.conv_op`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConvOp {
    /// candle ops: the reference.
    Plain,
    /// faer-backed custom ops with hand-written backward passes (docs/training-speed.md).
    #[default]
    Fast,
}

impl std::str::FromStr for ConvOp {
    type Err = String;
    /// The spelling of the config file (serde's names), for command-line flags.
    fn from_str(s: &str) -> Result<Self, String> {
        from_spelling(s).map_err(|e| format!("conv_op: {e}"))
    }
}

/// Parses `s` as the config file spells a closed choice; the error lists the valid ones.
fn from_spelling<'de, T: Deserialize<'de>>(s: &'de str) -> Result<T, serde::de::value::Error> {
    use serde::de::{value::StrDeserializer, IntoDeserializer};
    let d: StrDeserializer<'_, serde::de::value::Error> = s.into_deserializer();
    T::deserialize(d)
}

/// Replay buffer settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// Capacity in transitions; the oldest whole episodes are evicted (paper: 1M).
    pub capacity: usize,
    /// Save the buffer's contents with each checkpoint.
    pub save_with_checkpoint: bool,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            capacity: 1_000_000,
            save_with_checkpoint: true,
        }
    }
}

/// World-model training loop settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Sequences per batch (paper: 50).
    pub batch: usize,
    /// Steps per sequence (paper: 50).
    pub seq_len: usize,
    /// Parallel environments used for collection.
    pub envs: usize,
    /// Environment steps collected before the first update.
    pub prefill: usize,
    /// Train after every this many environment steps (paper: 5).
    pub train_every: usize,
    /// Model updates per training round (paper: 100).
    pub updates_per_train: usize,
    /// Total environment steps (paper: 1M).
    pub total_steps: usize,
    /// Write a checkpoint every this many environment steps (0: only at the end).
    pub checkpoint_every: usize,
    /// Stop with an error after this many consecutive non-finite losses.
    pub max_nonfinite: usize,
    /// Carry the recurrent state across consecutive replayed chunks: each batch row walks
    /// on through its episode and starts from the state its previous chunk ended in, so
    /// the model (and the actor on its states) trains on states as old as the robot's,
    /// not at most `seq_len` steps. Off: every sequence starts from h = 0. A resumed run
    /// starts new streams.
    pub carry_state: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            batch: 50,
            seq_len: 50,
            envs: 1,
            prefill: 5000,
            train_every: 5,
            updates_per_train: 100,
            total_steps: 1_000_000,
            checkpoint_every: 50_000,
            max_nonfinite: 10,
            carry_state: false,
        }
    }
}

/// Behaviour learning (actor-critic in imagination) and the agent's training loop
/// (paper Algorithm 1, docs/design.md §6). docs/agent.md explains every switch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// Imagination horizon H (paper: 15; the "H = 5" ablation sets 5).
    pub horizon: usize,
    /// lambda of the lambda-returns (paper: 0.95).
    pub lambda: f64,
    /// Discount gamma, multiplied by the predicted continue probability (paper: 0.99).
    pub gamma: f64,
    /// Entropy bonus eta of the actor (paper: 1e-3).
    pub entropy: f64,
    /// Optimiser of the actor (paper: lr 8e-5, clip 100).
    pub actor_adam: AdamConfig,
    /// Optimiser of the critic (paper: lr 8e-5, clip 100).
    pub critic_adam: AdamConfig,
    /// Replayed sequences (of `train.seq_len` steps) whose posterior states start one
    /// behaviour update's imagination (0: `train.batch`, as in the paper).
    pub imag_batch: usize,
    /// Behaviour (actor + critic) updates per training round (paper: 10).
    pub behaviour_updates: usize,
    /// Std of the Gaussian noise added to the normalised action while collecting (paper: 0.3).
    pub expl_noise: f64,
    /// The noise decays linearly to this value...
    pub expl_noise_min: f64,
    /// ...over this many environment steps (0: no annealing).
    pub expl_anneal_steps: usize,
    /// Collect with a sample of the actor (plus the noise) instead of its mode.
    pub collect_sample: bool,
    /// Stability switch `slow_critic`: lambda-return targets read a slow copy of the critic
    /// (`critic_target.*`), updated as an exponential moving average.
    pub slow_critic: bool,
    /// EMA rate of the slow critic per behaviour update.
    pub slow_critic_tau: f64,
    /// Stability switch `return_norm`: the actor objective is divided by max(1, S), S an EMA
    /// of the 95th minus 5th percentile of the lambda-returns (DreamerV3).
    pub return_norm: bool,
    /// EMA decay of the return scale S.
    pub return_norm_decay: f64,
    /// Stability switch `actor_out_scale`: the actor's output layer starts at this fraction
    /// of its He initialisation, so the first policy is not saturated (1: plain He).
    pub actor_out_scale: f64,
    /// Evaluate the deterministic actor every this many environment steps once the prefill
    /// is over (0: never).
    pub eval_every: usize,
    /// Episodes per evaluation (on seeds never used for training).
    pub eval_episodes: usize,
    /// Keep the weights of the best evaluation so far in `DIR/best/` (fewest collisions,
    /// then highest mean return; the evaluation seeds are never the test seeds).
    pub keep_best: bool,
    /// Weight `k` (per metre) of the frontier progress term added to the rewards the agent
    /// learns from (never to the reported returns): `k clamp(D - D', -0.06, 0.06)` with `D`
    /// the robot map's path length (m) to its nearest reachable frontier before the step and
    /// `D'` after it (0 where either has no frontier or the episode ended). One step moves at
    /// most 0.05 m, so the clamp only cuts the jumps when the nearest frontier changes.
    /// Needs `arch.inputs = "scan_map"`. 0: off.
    pub frontier_shaping: f64,
    /// Weight `beta` of the imitation term added to the actor loss: `beta * mean((tanh(mean)
    /// - a*)^2)` over the posterior states of replayed steps, with `a*` the scripted map
    /// follower's command for that step's observation (normalised; the follower sees only
    /// the network's input, so the target is what the follower would do in the learner's own
    /// states, as in DAgger). The imagined-return objective still shapes the actor; this
    /// term gives it the follower's way out of a room from the first updates on.
    /// Needs `arch.inputs = "scan_map"`. 0: off.
    pub imitation: f64,
    /// Weight of the same imitation term in the world-model loss: the actor's mode at the
    /// posterior states of the world-model batch (actor weights not updated by it) against
    /// the follower's commands, so the representation keeps what the command depends on
    /// (the frontier bearing and the free lanes of the scan), which reconstruction alone
    /// weighs little. Needs `arch.inputs = "scan_map"`. 0: off.
    pub imitation_wm: f64,
    /// How the scripted follower steers where it gives the imitation targets and where it
    /// drives (`teacher_drive`): `"lanes"` or `"field"` (docs/agent.md).
    pub teacher: Steering,
    /// Probability that a collected episode is driven by the follower instead of the actor
    /// (DAgger's mixing: the replay gets the follower's own trajectories as well as the
    /// actor's states, every step labelled with the follower's command). Decays linearly
    /// to 0 over `teacher_drive_steps` environment steps (0: constant). 0: off.
    pub teacher_drive: f64,
    /// See `teacher_drive`.
    pub teacher_drive_steps: usize,
}

impl Default for AgentConfig {
    fn default() -> Self {
        let adam = AdamConfig {
            lr: 8e-5,
            ..AdamConfig::default()
        };
        Self {
            horizon: 15,
            lambda: 0.95,
            gamma: 0.99,
            entropy: 1e-3,
            actor_adam: adam,
            critic_adam: adam,
            imag_batch: 0,
            behaviour_updates: 10,
            expl_noise: 0.3,
            expl_noise_min: 0.0,
            expl_anneal_steps: 500_000,
            collect_sample: true,
            slow_critic: true,
            slow_critic_tau: 0.02,
            return_norm: true,
            return_norm_decay: 0.99,
            actor_out_scale: 0.1,
            eval_every: 50_000,
            eval_episodes: 5,
            keep_best: true,
            frontier_shaping: 0.0,
            imitation: 0.0,
            imitation_wm: 0.0,
            teacher: Steering::Lanes,
            teacher_drive: 0.0,
            teacher_drive_steps: 0,
        }
    }
}

/// A whole run configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Name of the preset this config was resolved from.
    pub preset: String,
    /// Master seed.
    pub seed: u64,
    /// Network architecture (default: `Arch::PAPER`).
    pub arch: Arch,
    /// World-model loss, ablations and optimiser.
    pub world_model: WorldModelConfig,
    /// Replay buffer.
    pub replay: ReplayConfig,
    /// Training loop.
    pub train: TrainConfig,
    /// Off-policy baseline loop (SAC, TD3).
    pub off_policy: OffPolicyConfig,
    /// SAC.
    pub sac: SacConfig,
    /// TD3.
    pub td3: Td3Config,
    /// Behaviour learning and the agent's loop.
    pub agent: AgentConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            preset: "paper".into(),
            seed: 0,
            arch: Arch::PAPER,
            world_model: WorldModelConfig::default(),
            replay: ReplayConfig::default(),
            train: TrainConfig::default(),
            off_policy: OffPolicyConfig::default(),
            sac: SacConfig::default(),
            td3: Td3Config::default(),
            agent: AgentConfig::default(),
        }
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

impl Config {
    /// The built-in preset `name` over the defaults.
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        Self::resolve(name, &[])
    }

    /// Defaults, then preset `name`, then each `(label, toml_text)` overlay in order.
    pub fn resolve(name: &str, overlays: &[(&str, &str)]) -> Result<Self, ConfigError> {
        let text = preset_text(name).ok_or_else(|| ConfigError::UnknownPreset(name.into()))?;
        let mut table = toml::Table::try_from(Config::default())
            .map_err(|e| ConfigError::Invalid(e.to_string()))?;
        let mut layers = vec![(format!("preset {name}"), text.to_string())];
        layers.extend(overlays.iter().map(|(w, t)| (w.to_string(), t.to_string())));
        for (what, text) in layers {
            let over: toml::Table =
                toml::from_str(&text).map_err(|source| ConfigError::Parse { what, source })?;
            merge(&mut table, over);
        }
        table.insert("preset".into(), toml::Value::String(name.into()));
        let cfg: Config = table
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Invalid(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// This configuration with the TOML text `overlay` (named `what` in errors) merged over
    /// it, as `--config` merges over a preset, and validated.
    pub fn overlaid(&self, what: &str, overlay: &str) -> Result<Self, ConfigError> {
        let mut table =
            toml::Table::try_from(self).map_err(|e| ConfigError::Invalid(e.to_string()))?;
        let over: toml::Table = toml::from_str(overlay).map_err(|source| ConfigError::Parse {
            what: what.into(),
            source,
        })?;
        merge(&mut table, over);
        let cfg: Config = table
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Invalid(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Parses a resolved config (as written by [`Config::to_toml`]).
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|source| ConfigError::Parse {
            what: "config".into(),
            source,
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The resolved config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks ranges the types cannot express.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: &str| Err(ConfigError::Value(m.into()));
        if self.arch.validate().is_err() {
            return bad("arch: invalid architecture");
        }
        let k = self.agent.frontier_shaping;
        if !k.is_finite() || k < 0.0 {
            return bad("agent.frontier_shaping must be finite and >= 0");
        }
        if k > 0.0 && !self.arch.inputs.needs_pose() {
            return bad(
                "agent.frontier_shaping needs arch.inputs = \"scan_map\" (the robot's map)",
            );
        }
        let b = self.agent.imitation;
        if !b.is_finite() || b < 0.0 {
            return bad("agent.imitation must be finite and >= 0");
        }
        if b > 0.0 && !self.arch.inputs.needs_pose() {
            return bad("agent.imitation needs arch.inputs = \"scan_map\" (the robot's map)");
        }
        let b = self.agent.teacher_drive;
        if !(0.0..=1.0).contains(&b) {
            return bad("agent.teacher_drive must be a probability in [0, 1]");
        }
        if b > 0.0 && !self.arch.inputs.needs_pose() {
            return bad("agent.teacher_drive needs arch.inputs = \"scan_map\" (the robot's map)");
        }
        let b = self.agent.imitation_wm;
        if !b.is_finite() || b < 0.0 {
            return bad("agent.imitation_wm must be finite and >= 0");
        }
        if b > 0.0 && !self.arch.inputs.needs_pose() {
            return bad("agent.imitation_wm needs arch.inputs = \"scan_map\" (the robot's map)");
        }
        let w = &self.world_model;
        let finite_nonneg = [
            w.beta,
            w.free_nats,
            w.lambda_r,
            w.lambda_d,
            w.curiosity_alpha,
            w.adam.clip_norm,
        ];
        if finite_nonneg.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return bad("world_model: weights must be finite and >= 0");
        }
        if !(w.adam.lr.is_finite() && w.adam.lr > 0.0) {
            return bad("world_model.adam.lr must be > 0");
        }
        let t = &self.train;
        if t.batch == 0 || t.seq_len == 0 || t.envs == 0 || t.train_every == 0 {
            return bad("train: batch, seq_len, envs, train_every must be >= 1");
        }
        let g = &self.agent;
        let unit = [g.lambda, g.gamma, g.slow_critic_tau, g.return_norm_decay];
        if unit.iter().any(|x| !(0.0..=1.0).contains(x)) {
            return bad(
                "agent: lambda, gamma, slow_critic_tau, return_norm_decay must be in [0, 1]",
            );
        }
        let nonneg = [g.entropy, g.expl_noise, g.expl_noise_min, g.actor_out_scale];
        if nonneg.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return bad("agent: entropy, noise and scales must be finite and >= 0");
        }
        for a in [&g.actor_adam, &g.critic_adam] {
            if !(a.lr.is_finite() && a.lr > 0.0 && a.clip_norm.is_finite() && a.clip_norm >= 0.0) {
                return bad("agent: learning rates must be > 0 and clip norms >= 0");
            }
        }
        if g.horizon == 0 {
            return bad("agent.horizon must be >= 1");
        }
        if self.replay.capacity < t.seq_len {
            return bad("replay.capacity must hold at least one sequence");
        }
        let o = &self.off_policy;
        if o.batch == 0 || o.envs == 0 || o.train_every == 0 || o.chunk == 0 {
            return bad("off_policy: batch, envs, train_every, chunk must be >= 1");
        }
        let (s, d) = (&self.sac, &self.td3);
        let unit = [s.gamma, s.tau, d.gamma, d.tau];
        let pos = [
            s.actor_lr,
            s.critic_lr,
            s.alpha_lr,
            s.init_alpha,
            d.actor_lr,
            d.critic_lr,
        ];
        let nonneg = [
            s.clip_norm,
            d.clip_norm,
            d.policy_noise,
            d.noise_clip,
            d.expl_noise,
        ];
        if unit
            .iter()
            .any(|x| !(x.is_finite() && *x > 0.0 && *x <= 1.0))
            || pos.iter().any(|x| !(x.is_finite() && *x > 0.0))
            || nonneg.iter().any(|x| !(x.is_finite() && *x >= 0.0))
            || !(s.log_std_min.is_finite() && s.log_std_min < s.log_std_max)
            || !s.log_std_max.is_finite()
            || s.target_entropy.is_some_and(|x| !x.is_finite())
            || d.policy_delay == 0
        {
            return bad("sac/td3: gamma, tau in (0, 1]; rates > 0; noises >= 0; policy_delay >= 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
