//! Soft actor-critic (Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and
//! Applications"): twin Q with clipped double-Q targets, a tanh-squashed Gaussian actor, and
//! the temperature alpha tuned to an entropy target of `-dim(A)`.
//!
//! Parameters (docs/tensor-names.md): `sac.enc.*`, `sac.enc_target.*`, `sac.actor.*`,
//! `sac.q1.*`, `sac.q2.*`, `sac.q1_target.*`, `sac.q2_target.*`, `sac.log_alpha`.

use super::{adam, polyak, scalar, Agent, QNet, Terms, Transitions, Update};
use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::config::SacConfig;
use crate::nn::{he_init, mlp, Adam, ConvOps, Mlp, StepOutcome};
use crate::rng::{normal, Rng};
use crate::wm::Encoder;
use candle_core::{Result, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use vxs_runtime::Arch;

/// `0.5 * ln(2 pi)`.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// The SAC actor `sac.actor.*`: an MLP giving the pre-tanh mean and a log-std squashed into
/// `[log_std_min, log_std_max]` (CleanRL's smooth clamp).
#[derive(Clone, Debug)]
pub struct SacActor {
    net: Mlp,
    action: usize,
    log_std_min: f64,
    log_std_max: f64,
}

impl SacActor {
    /// Registers `fc0..`, `out` under `vb`.
    pub fn new(arch: &Arch, cfg: &SacConfig, vb: VarBuilder) -> Result<Self> {
        let action = arch.action as usize;
        let net = mlp(
            arch.embed as usize,
            arch.head_hidden as usize,
            arch.head_layers as usize,
            2 * action,
            vb,
        )?;
        Ok(Self {
            net,
            action,
            log_std_min: cfg.log_std_min,
            log_std_max: cfg.log_std_max,
        })
    }

    /// Pre-tanh mean and log-std, each `[N, action]`.
    pub fn dist(&self, e: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward(e)?;
        let mean = out.narrow(1, 0, self.action)?;
        let raw = out.narrow(1, self.action, self.action)?.tanh()?;
        let half = 0.5 * (self.log_std_max - self.log_std_min);
        let log_std = ((raw + 1.0)? * half)? + self.log_std_min;
        Ok((mean, log_std?))
    }

    /// The deterministic action `tanh(mean)`.
    pub fn mode(&self, e: &Tensor) -> Result<Tensor> {
        self.dist(e)?.0.tanh()
    }

    /// A reparameterised sample `tanh(mean + std * eps)` and its log-probability `[N]`
    /// (Gaussian log-density minus `log(1 - a^2 + 1e-6)`, SAC paper appendix C).
    pub fn sample(&self, e: &Tensor, rng: &mut Rng) -> Result<(Tensor, Tensor)> {
        let (mean, log_std) = self.dist(e)?;
        let eps = normal(rng, mean.shape(), mean.device())?;
        let u = (&mean + (log_std.exp()? * &eps)?)?;
        let a = u.tanh()?;
        let gauss = ((eps.sqr()? * -0.5)? - &log_std)? - HALF_LN_2PI;
        let squash = ((1.0 - a.sqr()?)? + 1e-6)?.log()?;
        let log_prob = (gauss? - squash)?.sum(1)?;
        Ok((a, log_prob))
    }
}

/// SAC: networks, temperature and three optimisers (critic + encoder, actor, alpha).
pub struct Sac {
    cfg: SacConfig,
    varmap: VarMap,
    enc: Encoder,
    enc_t: Encoder,
    actor: SacActor,
    q: [QNet; 2],
    q_t: [QNet; 2],
    log_alpha: Var,
    target_entropy: f64,
    critic_opt: Adam,
    actor_opt: Adam,
    alpha_opt: Adam,
}

impl Sac {
    /// Builds every network into the (empty) `varmap`, He-initialises them from `rng`,
    /// copies the online networks into the targets and sets `alpha = init_alpha`.
    pub fn new(
        arch: &Arch,
        cfg: &SacConfig,
        ops: ConvOps,
        varmap: &VarMap,
        rng: &mut Rng,
    ) -> Result<Self> {
        let vb =
            VarBuilder::from_varmap(varmap, candle_core::DType::F32, &candle_core::Device::Cpu)
                .pp("sac");
        let enc = Encoder::new(arch, ops, vb.pp("enc"))?;
        let enc_t = Encoder::new(arch, ops, vb.pp("enc_target"))?;
        let actor = SacActor::new(arch, cfg, vb.pp("actor"))?;
        let q = [QNet::new(arch, vb.pp("q1"))?, QNet::new(arch, vb.pp("q2"))?];
        let q_t = [
            QNet::new(arch, vb.pp("q1_target"))?,
            QNet::new(arch, vb.pp("q2_target"))?,
        ];
        vb.get_with_hints(1, "log_alpha", candle_nn::Init::Const(0.0))?;
        he_init(varmap, rng)?;
        let log_alpha = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::msg("poisoned varmap"))?["sac.log_alpha"]
            .clone();
        log_alpha.set(&Tensor::new(
            &[cfg.init_alpha.ln() as f32],
            log_alpha.device(),
        )?)?;
        for (o, t) in [
            ("enc", "enc_target"),
            ("q1", "q1_target"),
            ("q2", "q2_target"),
        ] {
            polyak(varmap, &format!("sac.{o}"), &format!("sac.{t}"), 1.0)?;
        }
        let clip = cfg.clip_norm;
        Ok(Self {
            critic_opt: adam(
                varmap,
                cfg.critic_lr,
                clip,
                &["sac.enc.", "sac.q1.", "sac.q2."],
            )?,
            actor_opt: adam(varmap, cfg.actor_lr, clip, &["sac.actor."])?,
            alpha_opt: adam(varmap, cfg.alpha_lr, clip, &["sac.log_alpha"])?,
            target_entropy: cfg.target_entropy.unwrap_or(-(arch.action as f64)),
            cfg: cfg.clone(),
            varmap: varmap.clone(),
            enc,
            enc_t,
            actor,
            q,
            q_t,
            log_alpha,
        })
    }

    /// The actor.
    pub fn actor(&self) -> &SacActor {
        &self.actor
    }

    /// The encoder.
    pub fn encoder(&self) -> &Encoder {
        &self.enc
    }

    /// The current temperature.
    pub fn alpha(&self) -> Result<f64> {
        scalar(&self.log_alpha.as_tensor().exp()?.sum_all()?)
    }

    /// The critic loss on `t` with the current weights (for tests and logs), with the
    /// target's next actions drawn from `rng`.
    pub fn critic_loss(&self, t: &Transitions, rng: &mut Rng) -> Result<Tensor> {
        let e = self.enc.forward(&t.obs)?;
        let y = self.target(t, rng)?;
        super::qnet::twin_q_loss(&self.q, &e, t, &y)
    }

    fn target(&self, t: &Transitions, rng: &mut Rng) -> Result<Tensor> {
        let alpha = self.alpha()?;
        let e2 = self.enc_t.forward(&t.next_obs)?.detach();
        let (a2, lp2) = self.actor.sample(&e2, rng)?;
        let q = self.q_t[0]
            .forward(&e2, &a2)?
            .minimum(&self.q_t[1].forward(&e2, &a2)?)?;
        let v = (q - (lp2 * alpha)?)?;
        let y = (&t.reward + ((&t.cont * v)? * self.cfg.gamma)?)?;
        Ok(y.detach())
    }
}

impl Sac {
    /// The critic half of an update: one step of the critics and encoder on `t`. Returns
    /// the embedding of `t.obs` (before the step) and the terms, or `None` if the loss or
    /// gradient was not finite (nothing changed).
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

    /// The actor loss `alpha * log pi(a|e) - min Q(e, a)` on the detached embedding `ed`,
    /// and the log-probabilities `[B]`.
    pub fn actor_loss(
        &self,
        ed: &Tensor,
        t: &Transitions,
        rng: &mut Rng,
    ) -> Result<(Tensor, Tensor)> {
        let alpha = self.alpha()?;
        let (a, lp) = self.actor.sample(ed, rng)?;
        let q = self.q[0]
            .forward(ed, &a)?
            .minimum(&self.q[1].forward(ed, &a)?)?;
        Ok((t.masked_mean(&((&lp * alpha)? - q)?)?, lp))
    }

    /// The actor and temperature half of an update, on the detached embedding `ed` with
    /// the current critics; `None` if a loss or gradient was not finite.
    pub fn actor_step(
        &mut self,
        ed: &Tensor,
        t: &Transitions,
        rng: &mut Rng,
    ) -> Result<Option<Terms>> {
        let mut terms = Terms::new();
        let alpha = self.alpha()?;
        let (actor, lp) = self.actor_loss(ed, t, rng)?;
        let al = scalar(&actor)?;
        if !al.is_finite() || self.actor_opt.step(&actor.backward()?)? == StepOutcome::NonFinite {
            return Ok(None);
        }
        let gap = (lp.detach() + self.target_entropy)?;
        let alpha_loss = t.masked_mean(
            &self
                .log_alpha
                .as_tensor()
                .exp()?
                .broadcast_mul(&gap)?
                .neg()?,
        )?;
        if self.alpha_opt.step(&alpha_loss.backward()?)? == StepOutcome::NonFinite {
            return Ok(None);
        }
        terms.insert("loss/actor".into(), al);
        terms.insert("loss/alpha".into(), scalar(&alpha_loss)?);
        terms.insert("metric/alpha".into(), alpha);
        terms.insert("metric/entropy".into(), -scalar(&t.masked_mean(&lp)?)?);
        Ok(Some(terms))
    }

    /// Polyak-averages the target encoder and critics towards the online ones (tau).
    pub fn update_targets(&self) -> Result<()> {
        for (o, tg) in [
            ("enc", "enc_target"),
            ("q1", "q1_target"),
            ("q2", "q2_target"),
        ] {
            polyak(
                &self.varmap,
                &format!("sac.{o}"),
                &format!("sac.{tg}"),
                self.cfg.tau,
            )?;
        }
        Ok(())
    }
}

impl Agent for Sac {
    /// Critic step, then actor and temperature with the updated critics (as in the paper's
    /// algorithm 1), then the targets; one actor update per critic update.
    fn update(&mut self, t: &Transitions, rng: &mut Rng) -> Result<Update> {
        let Some((ed, mut terms)) = self.critic_step(t, rng)? else {
            return Ok(Update::Skipped);
        };
        let Some(more) = self.actor_step(&ed, t, rng)? else {
            return Ok(Update::Skipped);
        };
        terms.extend(more);
        self.update_targets()?;
        Ok(Update::Applied(terms))
    }

    fn explore(&self, obs: &Tensor, rng: &mut Rng) -> Result<Tensor> {
        Ok(self.actor.sample(&self.enc.forward(obs)?, rng)?.0)
    }

    fn act(&self, obs: &Tensor) -> Result<Tensor> {
        self.actor.mode(&self.enc.forward(obs)?)
    }

    fn optimisers(&self) -> (&Adam, Vec<(&'static str, &Adam)>) {
        (
            &self.critic_opt,
            vec![("actor", &self.actor_opt), ("alpha", &self.alpha_opt)],
        )
    }

    fn load_optimisers(&mut self, ck: &Checkpoint) -> std::result::Result<(), CheckpointError> {
        ck.apply_optim(&mut self.critic_opt)?;
        ck.apply_optim_named("actor", &mut self.actor_opt)?;
        ck.apply_optim_named("alpha", &mut self.alpha_opt)
    }
}
