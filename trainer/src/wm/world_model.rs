//! The world model: encoder, RSSM, decoder, reward and continue heads, and their loss.

use super::batch::Batch;
use super::decoder::Decoder;
use super::dist::{bce_with_logits, gaussian_kl};
use super::encoder::Encoder;
use super::rssm::{Observed, Rssm, RssmState};
use crate::config::{CuriosityScale, WorldModelConfig};
use crate::nn::{he_init, mlp, Mlp};
use crate::rng::Rng;
use candle_core::{DType, Device, Result, Tensor, D};
use candle_nn::{VarBuilder, VarMap};
use std::collections::BTreeMap;
use vxs_runtime::Arch;

/// Name prefixes of every world-model parameter (for an optimiser over just the model).
pub const WM_PREFIXES: [&str; 8] = [
    "enc.", "dec.", "gru.", "trans.", "post.", "prior.", "reward.", "cont.",
];

/// The loss of one batch.
pub struct LossOutput {
    /// `recon + beta * kl_free + lambda_r * reward + lambda_d * cont`, to differentiate.
    pub total: Tensor,
    /// Named values: `loss/recon` (squared error summed over beams, mean over steps),
    /// `loss/kl` (mean KL(q || p) in nats), `loss/kl_free` (mean of max(free_nats, KL)),
    /// `loss/reward` (MSE), `loss/cont` (BCE), `loss/total`, and `metric/recon_mse` (per
    /// beam), `metric/reward_mae`, `metric/cont_acc`.
    pub terms: BTreeMap<String, f64>,
    /// The posterior pass, e.g. to start imagination from.
    pub observed: Observed,
}

/// A rollout of the prior from start states.
pub struct Imagined {
    /// States `[H + 1, N, deter + stoch]`; index 0 is the start.
    pub feat: Tensor,
    /// Actions `[H, N, action]`; action `k` leads from state `k` to `k + 1`.
    pub actions: Tensor,
}

/// The DREAMer-VXS world model (docs/design.md §5).
#[derive(Clone, Debug)]
pub struct WorldModel {
    arch: Arch,
    cfg: WorldModelConfig,
    enc: Encoder,
    dec: Decoder,
    rssm: Rssm,
    reward: Mlp,
    cont: Mlp,
    device: Device,
}

impl WorldModel {
    /// Registers every parameter under `vb` with the names of `docs/tensor-names.md` (zero;
    /// call [`he_init`] on the var map afterwards, or use [`WorldModel::build`]).
    pub fn new(arch: &Arch, cfg: &WorldModelConfig, vb: VarBuilder) -> Result<Self> {
        arch.validate()
            .map_err(|e| candle_core::Error::msg(format!("invalid arch: {e:?}")))?;
        let ops = super::conv_op(cfg.conv_op);
        let (hh, hl) = (arch.head_hidden as usize, arch.head_layers as usize);
        Ok(Self {
            arch: *arch,
            cfg: cfg.clone(),
            enc: Encoder::new(arch, ops, vb.pp("enc"))?,
            dec: Decoder::new(arch, ops, vb.pp("dec"))?,
            rssm: Rssm::new(arch, cfg.deterministic, cfg.no_recurrent, ops, vb.clone())?,
            reward: mlp(arch.state(), hh, hl, 1, vb.pp("reward"))?.with_ops(ops),
            cont: mlp(arch.state(), hh, hl, 1, vb.pp("cont"))?.with_ops(ops),
            device: vb.device().clone(),
        })
    }

    /// A fresh var map holding a He-initialised model drawn from `rng`.
    pub fn build(
        arch: &Arch,
        cfg: &WorldModelConfig,
        device: &Device,
        rng: &mut Rng,
    ) -> Result<(VarMap, Self)> {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
        let wm = Self::new(arch, cfg, vb)?;
        he_init(&varmap, rng)?;
        Ok((varmap, wm))
    }

    /// The same model with its weights as constants (sharing their storage, so optimiser
    /// steps show through). Imagining through it still gives gradients to the states and
    /// actions fed in, but backward computes none for the model's weights: the behaviour
    /// update, which never steps the model, uses it to skip that work.
    pub fn detached(&self) -> Self {
        Self {
            enc: self.enc.detached(),
            dec: self.dec.detached(),
            rssm: self.rssm.detached(),
            reward: self.reward.detached(),
            cont: self.cont.detached(),
            ..self.clone()
        }
    }

    /// The architecture.
    pub fn arch(&self) -> &Arch {
        &self.arch
    }

    /// The loss and ablation settings.
    pub fn config(&self) -> &WorldModelConfig {
        &self.cfg
    }

    /// The device the parameters live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The RSSM.
    pub fn rssm(&self) -> &Rssm {
        &self.rssm
    }

    /// The zero state for `batch` sequences.
    pub fn initial(&self, batch: usize) -> Result<RssmState> {
        self.rssm.initial(batch, &self.device)
    }

    /// Embeddings of observations `[.., arch.obs_len()]` -> `[.., embed]`.
    pub fn encode(&self, obs: &Tensor) -> Result<Tensor> {
        let dims = obs.dims().to_vec();
        let width = self.arch.obs_len();
        let e = self
            .enc
            .forward(&obs.reshape((obs.elem_count() / width, width))?)?;
        let mut out = dims;
        if let Some(l) = out.last_mut() {
            *l = self.arch.embed as usize;
        }
        e.reshape(out)
    }

    /// Reconstructed observations `[.., arch.obs_len()]` from model states `[.., state]`.
    pub fn decode(&self, feat: &Tensor) -> Result<Tensor> {
        let dims = feat.dims().to_vec();
        let s = self.arch.state();
        let o = self
            .dec
            .forward(&feat.reshape((feat.elem_count() / s, s))?)?;
        let mut out = dims;
        if let Some(l) = out.last_mut() {
            *l = self.arch.obs_len();
        }
        o.reshape(out)
    }

    /// Predicted reward `[..]` from model states `[.., state]`.
    pub fn reward(&self, feat: &Tensor) -> Result<Tensor> {
        self.reward.forward(feat)?.squeeze(D::Minus1)
    }

    /// Continue logit `[..]` from model states `[.., state]` (sigmoid: probability).
    pub fn cont_logit(&self, feat: &Tensor) -> Result<Tensor> {
        self.cont.forward(feat)?.squeeze(D::Minus1)
    }

    /// Posterior pass over a batch from `start`, resetting where `batch.is_first` is 1.
    /// `rng` draws the z samples; `None` uses the means.
    pub fn observe(
        &self,
        start: &RssmState,
        batch: &Batch,
        rng: Option<&mut Rng>,
    ) -> Result<Observed> {
        let embed = self.encode(&batch.obs)?;
        self.rssm
            .observe(start, &embed, &batch.prev_action, &batch.is_first, rng)
    }

    /// Rolls the prior forward `horizon` steps from `start [N]`, asking `policy` for the
    /// action `[N, action]` at each state `[N, state]`. Gradients flow through the dynamics.
    pub fn imagine<F>(
        &self,
        start: &RssmState,
        mut policy: F,
        horizon: usize,
        mut rng: Option<&mut Rng>,
    ) -> Result<Imagined>
    where
        F: FnMut(&Tensor) -> Result<Tensor>,
    {
        let mut state = start.clone();
        let mut feats = vec![state.feat()?];
        let mut actions = Vec::with_capacity(horizon);
        for _ in 0..horizon {
            let a = policy(feats.last().expect("non-empty"))?;
            let (next, _) = self.rssm.img_step(&state, &a, rng.as_deref_mut())?;
            feats.push(next.feat()?);
            actions.push(a);
            state = next;
        }
        let actions = if actions.is_empty() {
            Tensor::zeros(
                (0, start.h.dim(0)?, self.arch.action as usize),
                DType::F32,
                &self.device,
            )?
        } else {
            Tensor::stack(&actions, 0)?
        };
        Ok(Imagined {
            feat: Tensor::stack(&feats, 0)?,
            actions,
        })
    }

    /// Per-step `KL(q_t || p_t)` `[B, T]` of a posterior pass.
    pub fn kl(&self, obs: &Observed) -> Result<Tensor> {
        gaussian_kl(
            &obs.post.mean,
            &obs.post.std,
            &obs.prior.mean,
            &obs.prior.std,
        )
    }

    /// The curiosity signal on replayed sequences: per-transition `KL(q_t || p_t)` `[B, T]`,
    /// without gradients (`r_int = curiosity_alpha * KL`).
    pub fn intrinsic_kl(&self, batch: &Batch, rng: Option<&mut Rng>) -> Result<Tensor> {
        let reset = self.reset_mask(batch)?;
        let b = Batch {
            is_first: reset,
            ..batch.clone()
        };
        let obs = self.observe(&self.initial(batch.batch())?, &b, rng)?;
        Ok(self.kl(&obs)?.detach())
    }

    /// The curiosity bonus `alpha * f(KL)` for per-step KLs (`f` from `curiosity_scale`).
    pub fn intrinsic_reward(&self, kl: &Tensor) -> Result<Tensor> {
        let alpha = self.cfg.curiosity_alpha;
        match self.cfg.curiosity_scale {
            CuriosityScale::Log1p => kl.affine(1.0, 1.0)?.log()? * alpha,
            CuriosityScale::Linear => kl * alpha,
        }
    }

    /// The posterior over `batch` from `start` (see [`WorldModel::loss_from`]), or from
    /// h = 0 at every row's first step without one.
    pub fn observe_from(
        &self,
        batch: &Batch,
        start: Option<&RssmState>,
        rng: Option<&mut Rng>,
    ) -> Result<Observed> {
        match start {
            Some(s) => self.observe(s, batch, rng),
            None => {
                let b = Batch {
                    is_first: self.reset_mask(batch)?,
                    ..batch.clone()
                };
                self.observe(&self.initial(batch.batch())?, &b, rng)
            }
        }
    }

    /// `is_first` with the first step of every sequence set: a replayed sequence starts from
    /// h = 0 like an episode does.
    pub fn reset_mask(&self, batch: &Batch) -> Result<Tensor> {
        let (b, t) = (batch.batch(), batch.len());
        let first: Vec<f32> = (0..b * t)
            .map(|i| if i % t == 0 { 1.0 } else { 0.0 })
            .collect();
        let first = Tensor::from_vec(first, (b, t), &self.device)?;
        batch.is_first.maximum(&first)
    }

    /// The world-model loss of a batch; `rng` draws the z samples (`None`: means).
    pub fn loss(&self, batch: &Batch, rng: Option<&mut Rng>) -> Result<LossOutput> {
        self.loss_from(batch, None, rng)
    }

    /// [`WorldModel::loss`] from `start`, the state before each row's first step (carried
    /// from the previous chunk of the row's stream, `train.carry_state`); rows whose first
    /// step has `is_first` set start from h = 0 as always. `None`: every row starts from
    /// h = 0.
    pub fn loss_from(
        &self,
        batch: &Batch,
        start: Option<&RssmState>,
        rng: Option<&mut Rng>,
    ) -> Result<LossOutput> {
        let cfg = &self.cfg;
        let observed = self.observe_from(batch, start, rng)?;
        let feat = observed.feat()?;

        let recon = self.decode(&feat)?;
        let sq = (&recon - &batch.obs)?.sqr()?;
        let recon_loss = sq.sum(D::Minus1)?.mean_all()?;
        let recon_mse = sq.mean_all()?;

        let kl = self.kl(&observed)?;
        let kl_mean = kl.mean_all()?;
        let kl_free = kl.maximum(cfg.free_nats)?.mean_all()?;

        let intrinsic = self.intrinsic_reward(&kl.detach())?;
        let target = (&batch.reward + &intrinsic)?;
        let intrinsic = intrinsic.mean_all()?;
        let r_pred = self.reward(&feat)?;
        let r_err = (&r_pred - &target)?;
        let reward_loss = r_err.sqr()?.mean_all()?;
        let reward_mae = (&r_pred - &batch.reward)?.abs()?.mean_all()?;

        let c_logit = self.cont_logit(&feat)?;
        let cont_loss = bce_with_logits(&c_logit, &batch.cont)?.mean_all()?;
        let c_pred = c_logit.ge(0.0)?.to_dtype(DType::F32)?;
        let cont_acc = (c_pred - &batch.cont)?
            .abs()?
            .affine(-1.0, 1.0)?
            .mean_all()?;

        let total = (((&recon_loss + (&kl_free * cfg.beta)?)? + (&reward_loss * cfg.lambda_r)?)?
            + (&cont_loss * cfg.lambda_d)?)?;

        let mut terms = BTreeMap::new();
        for (k, v) in [
            ("loss/recon", &recon_loss),
            ("loss/kl", &kl_mean),
            ("loss/kl_free", &kl_free),
            ("loss/reward", &reward_loss),
            ("loss/cont", &cont_loss),
            ("loss/total", &total),
            ("reward/intrinsic", &intrinsic),
            ("metric/recon_mse", &recon_mse),
            ("metric/reward_mae", &reward_mae),
            ("metric/cont_acc", &cont_acc),
        ] {
            terms.insert(k.to_string(), v.to_scalar::<f32>()? as f64);
        }
        Ok(LossOutput {
            total,
            terms,
            observed,
        })
    }

    /// Open-loop prediction: observe the first `context` steps (posterior means), then roll
    /// the prior means forward with the batch's own actions for `horizon` steps and decode.
    /// Returns the predicted scans `[B, horizon, beams]` for steps `context..context+horizon`.
    pub fn open_loop(&self, batch: &Batch, context: usize, horizon: usize) -> Result<Tensor> {
        if context == 0 || context + horizon > batch.len() {
            candle_core::bail!(
                "open_loop: context {context} + horizon {horizon} exceeds {} steps",
                batch.len()
            );
        }
        let ctx = batch.narrow(0, context)?;
        let ctx = Batch {
            is_first: self.reset_mask(&ctx)?,
            ..ctx
        };
        let obs = self.observe(&self.initial(batch.batch())?, &ctx, None)?;
        let mut state = obs.last;
        let mut preds = Vec::with_capacity(horizon);
        for k in 0..horizon {
            let a = batch.prev_action.narrow(1, context + k, 1)?.squeeze(1)?;
            let (next, _) = self.rssm.img_step(&state, &a, None)?;
            preds.push(self.decode(&next.feat()?)?);
            state = next;
        }
        Tensor::stack(&preds, 1)
    }
}
