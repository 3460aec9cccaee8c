//! The critic `V(s)`: an MLP on the model state with one output (`critic.*`).

use crate::nn::{mlp, ConvOps, Mlp};
use candle_core::{Result, Tensor, D};
use candle_nn::VarBuilder;
use vxs_runtime::Arch;

/// The value network.
#[derive(Clone, Debug)]
pub struct Critic {
    net: Mlp,
}

impl Critic {
    /// Registers `fc0..` and `out` under `vb` (pass `vb.pp("critic")`).
    pub fn new(arch: &Arch, vb: VarBuilder) -> Result<Self> {
        let net = mlp(
            arch.state(),
            arch.head_hidden as usize,
            arch.head_layers as usize,
            1,
            vb,
        )?;
        Ok(Self { net })
    }

    /// The same critic with its layers computed by `ops`.
    pub fn with_ops(self, ops: ConvOps) -> Self {
        Self {
            net: self.net.with_ops(ops),
        }
    }

    /// The same critic with constant weights ([`crate::nn::Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            net: self.net.detached(),
        }
    }

    /// Values `[..]` of states `[.., state]`.
    pub fn forward(&self, feat: &Tensor) -> Result<Tensor> {
        self.net.forward(feat)?.squeeze(D::Minus1)
    }
}
