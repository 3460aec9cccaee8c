//! TD3 (Fujimoto et al. 2018, "Addressing Function Approximation Error in Actor-Critic
//! Methods"): twin Q with clipped double-Q targets, target policy smoothing (clipped Gaussian
//! noise on the target action) and delayed actor and target updates.
//!
//! Parameters (docs/tensor-names.md): `td3.enc.*`, `td3.enc_target.*`, `td3.actor.*`,
//! `td3.actor_target.*`, `td3.q1.*`, `td3.q2.*`, `td3.q1_target.*`, `td3.q2_target.*`.

use super::{adam, polyak, scalar, Agent, QNet, Terms, Transitions, Update};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::config::Td3Config;
use crate::nn::{he_init, mlp, Adam, ConvOps, Mlp, StepOutcome};
use crate::rng::{normal, Rng};
use crate::wm::Encoder;
use candle_core::{Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use vxs_runtime::Arch;

/// The deterministic TD3 actor `td3.actor.*`: `tanh(MLP(e))`.
#[derive(Clone, Debug)]
pub struct Td3Actor {
    net: Mlp,
}

impl Td3Actor {
    /// Registers `fc0..`, `out` under `vb`.
    pub fn new(arch: &Arch, vb: VarBuilder) -> Result<Self> {
        let net = mlp(
            arch.embed as usize,
            arch.head_hidden as usize,
            arch.head_layers as usize,
            arch.action as usize,
            vb,
        )?;
        Ok(Self { net })
    }

    /// The action `[N, action]` in `[-1, 1]`.
    pub fn forward(&self, e: &Tensor) -> Result<Tensor> {
        self.net.forward(e)?.tanh()
    }
}

/// TD3: networks, targets and two optimisers (critic + encoder, actor).
pub struct Td3 {
    cfg: Td3Config,
    varmap: VarMap,
    enc: Encoder,
    enc_t: Encoder,
    actor: Td3Actor,
    actor_t: Td3Actor,
    q: [QNet; 2],
    q_t: [QNet; 2],
    critic_opt: Adam,
    actor_opt: Adam,
}

const TARGETS: [(&str, &str); 4] = [
    ("td3.enc", "td3.enc_target"),
    ("td3.actor", "td3.actor_target"),
    ("td3.q1", "td3.q1_target"),
    ("td3.q2", "td3.q2_target"),
];

impl Td3 {
    /// Builds every network into the (empty) `varmap`, He-initialises them from `rng` and
    /// copies the online networks into the targets.
    pub fn new(
        arch: &Arch,
        cfg: &Td3Config,
        ops: ConvOps,
        varmap: &VarMap,
        rng: &mut Rng,
    ) -> Result<Self> {
        let vb =
            VarBuilder::from_varmap(varmap, candle_core::DType::F32, &candle_core::Device::Cpu)
                .pp("td3");
        let enc = Encoder::new(arch, ops, vb.pp("enc"))?;
        let enc_t = Encoder::new(arch, ops, vb.pp("enc_target"))?;
        let actor = Td3Actor::new(arch, vb.pp("actor"))?;
        let actor_t = Td3Actor::new(arch, vb.pp("actor_target"))?;
        let q = [QNet::new(arch, vb.pp("q1"))?, QNet::new(arch, vb.pp("q2"))?];
        let q_t = [
            QNet::new(arch, vb.pp("q1_target"))?,
            QNet::new(arch, vb.pp("q2_target"))?,
        ];
        he_init(varmap, rng)?;
        for (o, t) in TARGETS {
            polyak(varmap, o, t, 1.0)?;
        }
        let clip = cfg.clip_norm;
        Ok(Self {
            critic_opt: adam(
                varmap,
                cfg.critic_lr,
                clip,
                &["td3.enc.", "td3.q1.", "td3.q2."],
            )?,
            actor_opt: adam(varmap, cfg.actor_lr, clip, &["td3.actor."])?,
            cfg: cfg.clone(),
            varmap: varmap.clone(),
            enc,
            enc_t,
            actor,
            actor_t,
            q,
            q_t,
        })
    }

    /// The actor.
    pub fn actor(&self) -> &Td3Actor {
        &self.actor
    }

    /// Critic updates applied so far (the actor moves every `policy_delay` of them).
    pub fn critic_updates(&self) -> u64 {
        self.critic_opt.steps()
    }

    /// The critic loss on `t` with the current weights (target noise drawn from `rng`).
    pub fn critic_loss(&self, t: &Transitions, rng: &mut Rng) -> Result<Tensor> {
        let e = self.enc.forward(&t.obs)?;
        let y = self.target(t, rng)?;
        super::qnet::twin_q_loss(&self.q, &e, t, &y)
    }

    /// The actor loss `-Q1(e, pi(e))` on `t` (embedding detached).
    pub fn actor_loss(&self, t: &Transitions) -> Result<Tensor> {
        let ed = self.enc.forward(&t.obs)?.detach();
        self.actor_loss_on(&ed, t)
    }

    fn actor_loss_on(&self, ed: &Tensor, t: &Transitions) -> Result<Tensor> {
        let a = self.actor.forward(ed)?;
        t.masked_mean(&self.q[0].forward(ed, &a)?.neg()?)
    }

    fn target(&self, t: &Transitions, rng: &mut Rng) -> Result<Tensor> {
        let e2 = self.enc_t.forward(&t.next_obs)?.detach();
        let mu = self.actor_t.forward(&e2)?;
        let c = self.cfg.noise_clip;
        let noise =
            (normal(rng, mu.shape(), mu.device())? * self.cfg.policy_noise)?.clamp(-c, c)?;
        let a2 = (mu + noise)?.clamp(-1.0, 1.0)?;
        let q = self.q_t[0]
            .forward(&e2, &a2)?
            .minimum(&self.q_t[1].forward(&e2, &a2)?)?;
        let y = (&t.reward + ((&t.cont * q)? * self.cfg.gamma)?)?;
        Ok(y.detach())
    }
}

impl Td3 {
    /// The critic half of an update on `t`: returns the detached embedding of `t.obs` and
    /// the terms, or `None` if the loss or gradient was not finite (nothing changed).
    pub fn critic_step(
        &mut self,
        t: &Transitions,
        rng: &mut Rng,
    ) -> Result<Option<(Tensor, Terms)>> {
        let e = self.enc.forward(&t.obs)?;
        let y = self.target(t, rng)?;
        let terms = super::qnet::twin_q_step(&mut self.critic_opt, &self.q, &e, t, &y)?;
        Ok(terms.map(|terms| (e.detach(), terms)))
    }

    /// One actor step on the detached embedding `ed`; `None` if not finite.
    pub fn actor_step(&mut self, ed: &Tensor, t: &Transitions) -> Result<Option<f64>> {
        let actor = self.actor_loss_on(ed, t)?;
        let al = scalar(&actor)?;
        if !al.is_finite() || self.actor_opt.step(&actor.backward()?)? == StepOutcome::NonFinite {
            return Ok(None);
        }
        Ok(Some(al))
    }

    /// Polyak-averages every target (encoder, actor, critics) towards its online network.
    pub fn update_targets(&self) -> Result<()> {
        for (o, tg) in TARGETS {
            polyak(&self.varmap, o, tg, self.cfg.tau)?;
        }
        Ok(())
    }
}

impl Agent for Td3 {
    /// Critic step; every `policy_delay`-th critic step also an actor step and the target
    /// updates (the paper's algorithm 1).
    fn update(&mut self, t: &Transitions, rng: &mut Rng) -> Result<Update> {
        let Some((ed, mut terms)) = self.critic_step(t, rng)? else {
            return Ok(Update::Skipped);
        };
        if self
            .critic_opt
            .steps()
            .is_multiple_of(self.cfg.policy_delay as u64)
        {
            let Some(al) = self.actor_step(&ed, t)? else {
                return Ok(Update::Skipped);
            };
            terms.insert("loss/actor".into(), al);
            self.update_targets()?;
        }
        Ok(Update::Applied(terms))
    }

    fn explore(&self, obs: &Tensor, rng: &mut Rng) -> Result<Tensor> {
        let mu = self.act(obs)?;
        let noise = (normal(rng, mu.shape(), mu.device())? * self.cfg.expl_noise)?;
        (mu + noise)?.clamp(-1.0, 1.0)
    }

    fn act(&self, obs: &Tensor) -> Result<Tensor> {
        self.actor.forward(&self.enc.forward(obs)?)
    }

    fn optimisers(&self) -> (&Adam, Vec<(&'static str, &Adam)>) {
        (&self.critic_opt, vec![("actor", &self.actor_opt)])
    }

    fn load_optimisers(&mut self, ck: &Checkpoint) -> std::result::Result<(), CheckpointError> {
        ck.apply_optim(&mut self.critic_opt)?;
        ck.apply_optim_named("actor", &mut self.actor_opt)
    }
}
