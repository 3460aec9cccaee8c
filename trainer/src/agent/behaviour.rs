//! Behaviour learning in imagination (docs/design.md §6, Dreamer v1 with the stability switches
//! of docs/agent.md): roll the prior forward H steps from posterior start states with actions
//! from the actor, score the rollout with the predicted rewards, continue probabilities and
//! values, and fit the critic to the lambda-returns while the actor climbs them by
//! backpropagating through the learned dynamics.

use super::{Actor, Critic};
use crate::config::AgentConfig;
use crate::nn::{Adam, StepOutcome};
use crate::rng::Rng;
use crate::wm::{RssmState, WorldModel};
use candle_core::{Result, Tensor, Var, D};
use candle_nn::{VarBuilder, VarMap};
use std::collections::BTreeMap;
use vxs_runtime::Arch;

/// Lambda-returns of an imagined rollout, `[H, N]`:
/// `R_H = v_H`, `R_k = r_k + d_k ((1 - lambda) v_{k+1} + lambda R_{k+1})`,
/// where `reward [H, N]` is the reward on arriving at state `k + 1`, `disc [H, N]` is
/// `gamma * P(continue at state k + 1)` and `value [H + 1, N]` the values of states `0..=H`.
/// Differentiable in all inputs (callers detach what must not receive gradients).
pub fn lambda_return(
    reward: &Tensor,
    disc: &Tensor,
    value: &Tensor,
    lambda: f64,
) -> Result<Tensor> {
    let h = reward.dim(0)?;
    if disc.dim(0)? != h || value.dim(0)? != h + 1 {
        candle_core::bail!(
            "lambda_return: {h} rewards, {} discounts, {} values (need H, H, H + 1)",
            disc.dim(0)?,
            value.dim(0)?
        );
    }
    let mut next = value.get(h)?;
    let mut out = Vec::with_capacity(h);
    for k in (0..h).rev() {
        let boot = ((value.get(k + 1)? * (1.0 - lambda))? + (&next * lambda)?)?;
        next = (reward.get(k)? + (disc.get(k)? * boot)?)?;
        out.push(next.clone());
    }
    out.reverse();
    Tensor::stack(&out, 0)
}

/// The `q`-th quantile (0..1) of `x` by linear interpolation between order statistics.
fn quantile(sorted: &[f32], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let t = pos - lo as f64;
    sorted[lo] as f64 * (1.0 - t) + sorted[hi] as f64 * t
}

/// The two losses of one imagined batch, before any optimiser step.
pub struct BehaviourLosses {
    /// `-mean(w * R / max(1, S)) - eta * mean(w * entropy)`: gradients reach the actor
    /// through the actions and the dynamics (Dreamer v1).
    pub actor: Tensor,
    /// `mean(w * (V(s) - sg(R))^2) / 2` on stop-gradient states and targets.
    pub critic: Tensor,
    /// Named values (`loss/actor`, `loss/critic`, `behaviour/*`).
    pub terms: BTreeMap<String, f64>,
    /// The return range (95th - 5th percentile) of this batch, for the scale EMA.
    pub return_range: f64,
}

/// `action [N, 2]` (normalised) with the collision shield's speed cap, for models with
/// `arch.shield`: the robot's step caps the speed from the scan it reads, so imagination
/// caps it from the scan the model decodes from the state `feat [N, state]`. Without it the
/// actor is scored on imagined drives into walls that the robot never makes (and the model
/// never saw, since the replayed actions are the capped ones). Gradients pass where the cap
/// does not bind.
pub fn shield_imagined(wm: &WorldModel, feat: &Tensor, action: &Tensor) -> Result<Tensor> {
    let arch = wm.arch();
    let beams = arch.beams as usize;
    let scan = wm
        .decode(&feat.detach())?
        .narrow(D::Minus1, 0, beams)?
        .to_vec2::<f32>()?;
    // The largest normalised speed the shield lets through on each decoded scan.
    let caps: Vec<f32> = scan
        .iter()
        .map(|row| vxs_runtime::shield::apply(row, [1.0, 0.0], arch)[0])
        .collect();
    let n = caps.len();
    let cap = Tensor::from_vec(caps, (n, 1), feat.device())?;
    let v = action.narrow(1, 0, 1)?.minimum(&cap)?;
    let rest = action.narrow(1, 1, action.dim(1)? - 1)?;
    Tensor::cat(&[v, rest], 1)
}

/// States and targets of the imitation term (`agent.imitation`).
#[derive(Clone, Debug)]
pub struct Imitation {
    /// Model states `[N]` the actor's mode is evaluated at.
    pub states: RssmState,
    /// The normalised commands `[N, action]` it is pulled toward.
    pub target: Tensor,
}

/// Actor, critic, the slow critic and their optimisers.
pub struct Behaviour {
    /// The policy `actor.*`.
    pub actor: Actor,
    /// The value network `critic.*`.
    pub critic: Critic,
    /// The slow critic `critic_target.*` (an EMA of the critic; used when `slow_critic`).
    pub critic_target: Critic,
    /// Optimiser over `actor.*`.
    pub actor_adam: Adam,
    /// Optimiser over `critic.*`.
    pub critic_adam: Adam,
    /// The return scale S (EMA of the return range), used when `return_norm`.
    pub return_scale: f64,
    cfg: AgentConfig,
    varmap: VarMap,
}

fn vars_with_prefix(varmap: &VarMap, prefix: &str) -> Result<Vec<(String, Var)>> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::msg("poisoned varmap"))?;
    let mut v: Vec<(String, Var)> = data
        .iter()
        .filter(|(k, _)| k.starts_with(prefix))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(v)
}

impl Behaviour {
    /// Registers `actor.*`, `critic.*` and `critic_target.*` in `varmap` (zero; initialise the
    /// var map, then call [`Behaviour::after_init`]).
    pub fn new(arch: &Arch, cfg: &AgentConfig, varmap: &VarMap, vb: VarBuilder) -> Result<Self> {
        let actor = Actor::new(arch, vb.pp("actor"))?;
        let critic = Critic::new(arch, vb.pp("critic"))?;
        let critic_target = Critic::new(arch, vb.pp("critic_target"))?;
        let actor_adam = Adam::new_filtered(varmap, cfg.actor_adam, |n| n.starts_with("actor."))?;
        let critic_adam =
            Adam::new_filtered(varmap, cfg.critic_adam, |n| n.starts_with("critic."))?;
        Ok(Self {
            actor,
            critic,
            critic_target,
            actor_adam,
            critic_adam,
            return_scale: 0.0,
            cfg: cfg.clone(),
            varmap: varmap.clone(),
        })
    }

    /// The same networks computed by `ops` (the world model's `conv_op` set; the weights
    /// are shared, only the implementation of the layers changes).
    pub fn with_ops(mut self, ops: crate::nn::ConvOps) -> Self {
        self.actor = self.actor.with_ops(ops);
        self.critic = self.critic.with_ops(ops);
        self.critic_target = self.critic_target.with_ops(ops);
        self
    }

    /// After He initialisation: shrinks the actor's output layer by `actor_out_scale` and
    /// copies the critic into the slow critic.
    pub fn after_init(&self) -> Result<()> {
        for (name, var) in vars_with_prefix(&self.varmap, "actor.out.")? {
            if name.ends_with("weight") {
                var.set(&(var.as_tensor() * self.cfg.actor_out_scale)?)?;
            }
        }
        self.update_target(1.0)
    }

    /// `target <- (1 - tau) target + tau critic`.
    fn update_target(&self, tau: f64) -> Result<()> {
        let src = vars_with_prefix(&self.varmap, "critic.")?;
        let dst = vars_with_prefix(&self.varmap, "critic_target.")?;
        for ((sn, s), (dn, d)) in src.iter().zip(dst.iter()) {
            if sn.trim_start_matches("critic.") != dn.trim_start_matches("critic_target.") {
                candle_core::bail!("critic and critic_target differ: {sn} vs {dn}");
            }
            let t = ((d.as_tensor() * (1.0 - tau))? + (s.as_tensor() * tau)?)?;
            d.set(&t)?;
        }
        Ok(())
    }

    /// The agent configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// Imagines `horizon` steps from `start [N]` (gradients cut at the start) and builds both
    /// losses; nothing is updated. `imitation`, when given, adds the term that pulls the
    /// actor's mode at its states toward its commands with weight `agent.imitation` (the map
    /// follower's, see [`AgentConfig::imitation`]).
    pub fn losses(
        &self,
        wm: &WorldModel,
        start: &RssmState,
        imitation: Option<&Imitation>,
        rng: &mut Rng,
    ) -> Result<BehaviourLosses> {
        let cfg = &self.cfg;
        let hor = cfg.horizon;
        // Only the actor and the critic are stepped here: the model and the value network
        // of the targets take part with constant weights, so backward computes gradients
        // for the imagined states and actions but not for their weights.
        let wm = wm.detached();
        let mut state = start.detach();
        let mut feats = vec![state.feat()?];
        let mut log_probs = Vec::with_capacity(hor);
        for _ in 0..hor {
            // The actor sees a stop-gradient state; its action still carries gradients
            // into the dynamics, which is the Dreamer-v1 path.
            let feat = feats.last().expect("non-empty").detach();
            let s = self.actor.sample(&feat, rng)?;
            let action = if wm.arch().shield {
                shield_imagined(&wm, &feat, &s.action)?
            } else {
                s.action
            };
            let (next, _) = wm.rssm().img_step(&state, &action, Some(rng))?;
            log_probs.push(s.log_prob);
            feats.push(next.feat()?);
            state = next;
        }
        let feat = Tensor::stack(&feats, 0)?; // [H + 1, N, S]
        let after = feat.narrow(0, 1, hor)?;
        let reward = wm.reward(&after)?; // [H, N]
        let cont = candle_nn::ops::sigmoid(&wm.cont_logit(&after)?)?;
        let disc = (cont * cfg.gamma)?;
        let value_net = if cfg.slow_critic {
            self.critic_target.detached()
        } else {
            self.critic.detached()
        };
        let value = value_net.forward(&feat)?; // [H + 1, N]
        let ret = lambda_return(&reward, &disc, &value, cfg.lambda)?; // [H, N]

        // Weight of step k: probability the imagined episode is still running there.
        let disc_d = disc.detach();
        let n = disc.dim(1)?;
        let mut w = vec![Tensor::ones(n, candle_core::DType::F32, feat.device())?];
        for k in 1..hor {
            let prev = w[k - 1].clone();
            w.push((prev * disc_d.get(k - 1)?)?);
        }
        let weight = Tensor::stack(&w, 0)?;

        let mut r: Vec<f32> = ret.detach().flatten_all()?.to_vec1()?;
        r.retain(|x| x.is_finite());
        r.sort_by(|a, b| a.total_cmp(b));
        let return_range = quantile(&r, 0.95) - quantile(&r, 0.05);
        let scale = if cfg.return_norm {
            self.return_scale.max(1.0)
        } else {
            1.0
        };
        let log_prob = Tensor::stack(&log_probs, 0)?; // [H, N]
        let entropy = log_prob.neg()?;
        let objective = ((&weight * &ret)?.mean_all()? / scale)?;
        let ent_term = (&weight * &entropy)?.mean_all()?;
        let mut actor = (objective.neg()? - (&ent_term * cfg.entropy)?)?;
        let imitation = match imitation {
            Some(im) if cfg.imitation > 0.0 => {
                let mode = self.actor.mode(&im.states.feat()?.detach())?;
                let mse = (mode - &im.target)?.sqr()?.mean_all()?;
                actor = (actor + (&mse * cfg.imitation)?)?;
                Some(mse)
            }
            _ => None,
        };

        let v = self.critic.forward(&feat.narrow(0, 0, hor)?.detach())?;
        let err = (v - ret.detach())?;
        let critic = ((&weight * err.sqr()?)?.mean_all()? * 0.5)?;

        let mut terms = BTreeMap::new();
        let s = |t: &Tensor| -> Result<f64> { Ok(t.to_scalar::<f32>()? as f64) };
        terms.insert("loss/actor".into(), s(&actor)?);
        terms.insert("loss/critic".into(), s(&critic)?);
        if let Some(m) = &imitation {
            terms.insert("loss/imitation".into(), s(m)?);
        }
        terms.insert("behaviour/return".into(), s(&ret.mean_all()?)?);
        terms.insert("behaviour/return_range".into(), return_range);
        terms.insert("behaviour/imag_reward".into(), s(&reward.mean_all()?)?);
        terms.insert("behaviour/value".into(), s(&value.mean_all()?)?);
        terms.insert("behaviour/entropy".into(), s(&entropy.mean_all()?)?);
        terms.insert(
            "behaviour/cont".into(),
            s(&(disc.mean_all()? / cfg.gamma)?)?,
        );
        Ok(BehaviourLosses {
            actor,
            critic,
            terms,
            return_range,
        })
    }

    /// One behaviour update from `start`: actor step, critic step, slow-critic EMA, return
    /// scale EMA. Returns the named terms (with `grad/actor`, `grad/critic`) or `None` when
    /// a loss or gradient was not finite (nothing changed then).
    pub fn update(
        &mut self,
        wm: &WorldModel,
        start: &RssmState,
        imitation: Option<&Imitation>,
        rng: &mut Rng,
    ) -> Result<Option<BTreeMap<String, f64>>> {
        let l = self.losses(wm, start, imitation, rng)?;
        let (ta, tc) = (l.terms["loss/actor"], l.terms["loss/critic"]);
        if !ta.is_finite() || !tc.is_finite() || !l.return_range.is_finite() {
            return Ok(None);
        }
        let ga = l.actor.backward()?;
        let gc = l.critic.backward()?;
        // Check both before changing anything, so a skipped update changes nothing.
        let na = self.actor_adam.grad_norm(&ga)?;
        let nc = self.critic_adam.grad_norm(&gc)?;
        if !na.is_finite() || !nc.is_finite() {
            return Ok(None);
        }
        let mut terms = l.terms;
        for (name, adam, g) in [
            ("grad/actor", &mut self.actor_adam, &ga),
            ("grad/critic", &mut self.critic_adam, &gc),
        ] {
            match adam.step(g)? {
                StepOutcome::Updated { grad_norm, .. } => {
                    terms.insert(name.into(), grad_norm);
                }
                StepOutcome::NonFinite => return Ok(None),
            }
        }
        if self.cfg.slow_critic {
            self.update_target(self.cfg.slow_critic_tau)?;
        }
        let d = self.cfg.return_norm_decay;
        self.return_scale = if self.actor_adam.steps() == 1 {
            l.return_range
        } else {
            d * self.return_scale + (1.0 - d) * l.return_range
        };
        terms.insert("behaviour/return_scale".into(), self.return_scale);
        Ok(Some(terms))
    }
}
