//! The critic: `Q(e, a)` as an MLP on the embedding concatenated with the normalised action.

use super::{scalar, Terms, Transitions};
use crate::nn::{mlp, Adam, Mlp, StepOutcome};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use vxs_runtime::Arch;

/// `Q(e, a)`, parameters `fc0..fc{head_layers-1}`, `out` under the caller's prefix.
#[derive(Clone, Debug)]
pub struct QNet {
    net: Mlp,
}

impl QNet {
    /// Registers an MLP `embed + action -> head_hidden x head_layers (ELU) -> 1` under `vb`
    /// (the sizes of the DREAMer-VXS heads, docs/design.md §5).
    pub fn new(arch: &Arch, vb: VarBuilder) -> Result<Self> {
        let net = mlp(
            arch.embed as usize + arch.action as usize,
            arch.head_hidden as usize,
            arch.head_layers as usize,
            1,
            vb,
        )?;
        Ok(Self { net })
    }

    /// `Q [N]` for embeddings `e [N, embed]` and actions `a [N, action]`.
    pub fn forward(&self, e: &Tensor, a: &Tensor) -> Result<Tensor> {
        self.net.forward(&Tensor::cat(&[e, a], 1)?)?.squeeze(1)
    }
}

/// The twin-Q regression loss `mean((Q1(e, a) - y)^2 + (Q2(e, a) - y)^2)` over the valid
/// transitions (SAC and TD3 share it; only their targets `y` differ).
pub fn twin_q_loss(q: &[QNet; 2], e: &Tensor, t: &Transitions, y: &Tensor) -> Result<Tensor> {
    let d1 = (q[0].forward(e, &t.action)? - y)?.sqr()?;
    let d2 = (q[1].forward(e, &t.action)? - y)?.sqr()?;
    t.masked_mean(&(d1 + d2)?)
}

/// One step of `opt` (the critics and the encoder) on [`twin_q_loss`]; `None` when the
/// loss or the gradient is not finite (nothing changed).
pub fn twin_q_step(
    opt: &mut Adam,
    q: &[QNet; 2],
    e: &Tensor,
    t: &Transitions,
    y: &Tensor,
) -> Result<Option<Terms>> {
    let critic = twin_q_loss(q, e, t, y)?;
    let c = scalar(&critic)?;
    if !c.is_finite() {
        return Ok(None);
    }
    let StepOutcome::Updated { grad_norm, .. } = opt.step(&critic.backward()?)? else {
        return Ok(None);
    };
    let mut terms = Terms::new();
    terms.insert("loss/critic".into(), c);
    terms.insert("metric/critic_grad_norm".into(), grad_norm);
    terms.insert("metric/target_q".into(), scalar(&t.masked_mean(y)?)?);
    Ok(Some(terms))
}
