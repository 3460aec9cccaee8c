//! Multi-layer perceptron: `fc0 .. fc{n-1}` each followed by ELU, then a linear `out`.

use super::linear::{linear, Linear};
use super::ConvOps;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// An MLP with ELU (alpha 1) hidden layers and a linear output layer.
#[derive(Clone, Debug)]
pub struct Mlp {
    hidden: Vec<Linear>,
    out: Linear,
}

impl Mlp {
    /// The same network with its layers and ELU computed by `ops`.
    pub fn with_ops(self, ops: ConvOps) -> Self {
        Self {
            hidden: self.hidden.into_iter().map(|l| l.with_ops(ops)).collect(),
            out: self.out.with_ops(ops),
        }
    }

    /// Applies the MLP to `x [..., in]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut x = x.clone();
        for l in &self.hidden {
            x = l.forward_elu(&x)?;
        }
        self.out.forward(&x)
    }

    /// The same network with constant weights ([`Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            hidden: self.hidden.iter().map(Linear::detached).collect(),
            out: self.out.detached(),
        }
    }

    /// The hidden layers, first to last.
    pub fn hidden(&self) -> &[Linear] {
        &self.hidden
    }

    /// The output layer.
    pub fn out(&self) -> &Linear {
        &self.out
    }
}

/// Registers `fc0..fc{layers-1}` and `out` under `vb`.
pub fn mlp(
    input: usize,
    width: usize,
    layers: usize,
    output: usize,
    vb: VarBuilder,
) -> Result<Mlp> {
    let mut hidden = Vec::with_capacity(layers);
    let mut d = input;
    for i in 0..layers {
        hidden.push(linear(d, width, vb.pp(format!("fc{i}")))?);
        d = width;
    }
    let out = linear(d, output, vb.pp("out"))?;
    Ok(Mlp { hidden, out })
}
