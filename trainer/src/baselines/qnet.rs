//! The critic: `Q(e, a)` as an MLP on the embedding concatenated with the normalised action.

use crate::nn::{mlp, Mlp};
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
    /// (the sizes of the DREAMer-VXS heads, SPEC section 3).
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
