//! Recurrent state-space model: `h_t = GRU(h_{t-1}, [z_{t-1}; a_{t-1}])`, prior `p(z_t | h_t)`,
//! posterior `q(z_t | h_t, e_t)`, both diagonal Gaussians with `std = softplus(.) + min_std`.
//!
//! Ablations: `deterministic` uses the means as z and fixes both stds at 1, so the KL term
//! becomes `0.5 * |mean_q - mean_p|^2` and still trains the prior; `no_recurrent` replaces the
//! GRU by a feed-forward `h_t = trans(z_{t-1}, a_{t-1})` (`trans.fc0` ELU, `trans.out`), so
//! h carries no memory beyond the previous latent and action.

use super::dist::softplus;
use crate::nn::{gru, mlp, ConvOps, Gru, Mlp};
use crate::rng::{normal, Rng};
use candle_core::{DType, Device, Result, Tensor};
use candle_nn::VarBuilder;
use vxs_runtime::Arch;

/// The recurrent state of a batch: `h [N, deter]`, `z [N, stoch]`.
#[derive(Clone, Debug)]
pub struct RssmState {
    /// Deterministic state.
    pub h: Tensor,
    /// Stochastic latent.
    pub z: Tensor,
}

impl RssmState {
    /// The model state `s = [h; z]` `[N, deter + stoch]` the heads read.
    pub fn feat(&self) -> Result<Tensor> {
        Tensor::cat(&[&self.h, &self.z], 1)
    }

    /// The state with gradients cut.
    pub fn detach(&self) -> Self {
        Self {
            h: self.h.detach(),
            z: self.z.detach(),
        }
    }
}

/// A diagonal Gaussian over z.
#[derive(Clone, Debug)]
pub struct Latent {
    /// Mean `[.., stoch]`.
    pub mean: Tensor,
    /// Standard deviation `[.., stoch]`.
    pub std: Tensor,
}

/// The result of [`Rssm::observe`] over `B x T` steps, all stacked `[B, T, ..]`.
#[derive(Clone, Debug)]
pub struct Observed {
    /// Deterministic states `[B, T, deter]`.
    pub h: Tensor,
    /// Posterior latents used as z `[B, T, stoch]`.
    pub z: Tensor,
    /// Posterior distributions.
    pub post: Latent,
    /// Prior distributions.
    pub prior: Latent,
    /// The state after the last step, to continue from.
    pub last: RssmState,
}

impl Observed {
    /// Model states `[B, T, deter + stoch]`.
    pub fn feat(&self) -> Result<Tensor> {
        Tensor::cat(&[&self.h, &self.z], 2)
    }
}

/// The RSSM's parameters: `gru.*` (or `trans.*`), `post.*`, `prior.*`.
#[derive(Clone, Debug)]
pub struct Rssm {
    gru: Option<Gru>,
    trans: Option<Mlp>,
    post: Mlp,
    prior: Mlp,
    deter: usize,
    stoch: usize,
    min_std: f64,
    deterministic: bool,
}

impl Rssm {
    /// Registers the RSSM at the root of `vb` (names `gru`, `post`, `prior`, or `trans`);
    /// its layers use `ops`.
    pub fn new(
        arch: &Arch,
        deterministic: bool,
        no_recurrent: bool,
        ops: ConvOps,
        vb: VarBuilder,
    ) -> Result<Self> {
        let (d, s, a) = (
            arch.deter as usize,
            arch.stoch as usize,
            arch.action as usize,
        );
        let lh = arch.latent_hidden as usize;
        let (gru, trans) = if no_recurrent {
            (
                None,
                Some(mlp(s + a, lh, 1, d, vb.pp("trans"))?.with_ops(ops)),
            )
        } else {
            (Some(gru(s + a, d, vb.pp("gru"))?.with_ops(ops)), None)
        };
        Ok(Self {
            gru,
            trans,
            post: mlp(d + arch.embed as usize, lh, 1, 2 * s, vb.pp("post"))?.with_ops(ops),
            prior: mlp(d, lh, 1, 2 * s, vb.pp("prior"))?.with_ops(ops),
            deter: d,
            stoch: s,
            min_std: arch.latent_min_std as f64,
            deterministic,
        })
    }

    /// The same model with constant weights ([`crate::nn::Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            gru: self.gru.as_ref().map(Gru::detached),
            trans: self.trans.as_ref().map(Mlp::detached),
            post: self.post.detached(),
            prior: self.prior.detached(),
            ..self.clone()
        }
    }

    /// The all-zero state for `n` sequences (the first step of an episode starts from h = 0).
    pub fn initial(&self, n: usize, device: &Device) -> Result<RssmState> {
        Ok(RssmState {
            h: Tensor::zeros((n, self.deter), DType::F32, device)?,
            z: Tensor::zeros((n, self.stoch), DType::F32, device)?,
        })
    }

    fn dist(&self, out: &Tensor) -> Result<Latent> {
        let mean = out.narrow(1, 0, self.stoch)?;
        let std = if self.deterministic {
            mean.ones_like()?
        } else {
            (softplus(&out.narrow(1, self.stoch, self.stoch)?)? + self.min_std)?
        };
        Ok(Latent { mean, std })
    }

    /// `p(z | h)` for `h [N, deter]`.
    pub fn prior(&self, h: &Tensor) -> Result<Latent> {
        self.dist(&self.prior.forward(h)?)
    }

    /// `q(z | h, e)` for `h [N, deter]`, `e [N, embed]`.
    pub fn posterior(&self, h: &Tensor, e: &Tensor) -> Result<Latent> {
        self.dist(&self.post.forward(&Tensor::cat(&[h, e], 1)?)?)
    }

    /// `z = mean + std * eps` with `eps` from `rng`; the mean when `rng` is `None` or the
    /// model is deterministic.
    pub fn sample(&self, d: &Latent, rng: Option<&mut Rng>) -> Result<Tensor> {
        match rng {
            Some(rng) if !self.deterministic => {
                let eps = normal(rng, d.mean.shape().clone(), d.mean.device())?;
                &d.mean + (&d.std * eps)?
            }
            _ => Ok(d.mean.clone()),
        }
    }

    /// The next deterministic state from `prev` and the normalised action `a [N, action]`.
    pub fn deter_step(&self, prev: &RssmState, a: &Tensor) -> Result<Tensor> {
        let x = Tensor::cat(&[&prev.z, a], 1)?;
        match (&self.gru, &self.trans) {
            (Some(g), _) => g.forward(&x, &prev.h),
            (None, Some(t)) => t.forward(&x),
            (None, None) => candle_core::bail!("rssm has no transition"),
        }
    }

    /// One imagined step: `h' = f(h, z, a)`, `z' ~ p(z | h')`.
    pub fn img_step(
        &self,
        prev: &RssmState,
        a: &Tensor,
        rng: Option<&mut Rng>,
    ) -> Result<(RssmState, Latent)> {
        let h = self.deter_step(prev, a)?;
        let prior = self.prior(&h)?;
        let z = self.sample(&prior, rng)?;
        Ok((RssmState { h, z }, prior))
    }

    /// One observed step. `keep [N, 1]` is 0 where this step starts an episode: there the
    /// state is reset to h = 0 (and the previous z, a are ignored).
    pub fn obs_step(
        &self,
        prev: &RssmState,
        a: &Tensor,
        e: &Tensor,
        keep: &Tensor,
        rng: Option<&mut Rng>,
    ) -> Result<(RssmState, Latent, Latent)> {
        let masked = RssmState {
            h: prev.h.broadcast_mul(keep)?,
            z: prev.z.broadcast_mul(keep)?,
        };
        let a = a.broadcast_mul(keep)?;
        let h = self.deter_step(&masked, &a)?.broadcast_mul(keep)?;
        let prior = self.prior(&h)?;
        let post = self.posterior(&h, e)?;
        let z = self.sample(&post, rng)?;
        Ok((RssmState { h, z }, post, prior))
    }

    /// Runs the posterior over sequences: `embed [B, T, embed]`, `prev_action [B, T, action]`,
    /// `reset [B, T]` (1 where the step starts an episode), starting from `start`.
    pub fn observe(
        &self,
        start: &RssmState,
        embed: &Tensor,
        prev_action: &Tensor,
        reset: &Tensor,
        mut rng: Option<&mut Rng>,
    ) -> Result<Observed> {
        let (_b, t, _) = embed.dims3()?;
        let keep = reset.affine(-1.0, 1.0)?;
        let mut state = start.clone();
        let (mut hs, mut zs) = (Vec::with_capacity(t), Vec::with_capacity(t));
        let (mut pm, mut ps, mut qm, mut qs) = (vec![], vec![], vec![], vec![]);
        for i in 0..t {
            let e = embed.narrow(1, i, 1)?.squeeze(1)?;
            let a = prev_action.narrow(1, i, 1)?.squeeze(1)?;
            let k = keep.narrow(1, i, 1)?;
            let (next, post, prior) = self.obs_step(&state, &a, &e, &k, rng.as_deref_mut())?;
            hs.push(next.h.clone());
            zs.push(next.z.clone());
            qm.push(post.mean);
            qs.push(post.std);
            pm.push(prior.mean);
            ps.push(prior.std);
            state = next;
        }
        let st = |v: Vec<Tensor>| Tensor::stack(&v, 1);
        Ok(Observed {
            h: st(hs)?,
            z: st(zs)?,
            post: Latent {
                mean: st(qm)?,
                std: st(qs)?,
            },
            prior: Latent {
                mean: st(pm)?,
                std: st(ps)?,
            },
            last: state,
        })
    }
}
