//! Fully connected layer, PyTorch layout (`weight [out, in]`, `y = x W^T + b`).

use candle_core::{Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

use super::{ConvOps, LinearFn};

/// A linear layer.
#[derive(Clone, Debug)]
pub struct Linear {
    weight: Tensor,
    bias: Tensor,
    op: LinearFn,
    op_elu: LinearFn,
}

impl Linear {
    /// Wraps existing tensors (`weight [out, in]`, `bias [out]`).
    pub fn new(weight: Tensor, bias: Tensor) -> Self {
        Self {
            weight,
            bias,
            op: ConvOps::PLAIN.linear,
            op_elu: ConvOps::PLAIN.linear_elu,
        }
    }

    /// The same layer computed by `ops` (`linear`, and `linear_elu` for [`Linear::forward_elu`]).
    pub fn with_ops(mut self, ops: ConvOps) -> Self {
        self.op = ops.linear;
        self.op_elu = ops.linear_elu;
        self
    }

    /// The same layer with its weights as constants (they share storage with the
    /// parameters, so later optimiser steps show through): gradients still reach the
    /// input, but backward computes none for the weights.
    pub fn detached(&self) -> Self {
        Self {
            weight: self.weight.detach(),
            bias: self.bias.detach(),
            ..self.clone()
        }
    }

    /// The weight `[out, in]`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The bias `[out]`.
    pub fn bias(&self) -> &Tensor {
        &self.bias
    }

    /// Applies the layer to `x [..., in]`, giving `[..., out]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.apply(x, self.op)
    }

    /// `elu(x W^T + b)` (alpha 1), fused into one op by the fast ops.
    pub fn forward_elu(&self, x: &Tensor) -> Result<Tensor> {
        self.apply(x, self.op_elu)
    }

    fn apply(&self, x: &Tensor, op: LinearFn) -> Result<Tensor> {
        let dims = x.dims().to_vec();
        let inp = *dims.last().unwrap_or(&0);
        let rows = x.elem_count() / inp.max(1);
        let y = op(&x.reshape((rows, inp))?, &self.weight, &self.bias)?;
        let mut out = dims;
        if let Some(l) = out.last_mut() {
            *l = self.weight.dim(0)?;
        }
        let y = y.reshape(out)?;
        debug_assert_eq!(y.dim(D::Minus1)?, self.weight.dim(0)?);
        Ok(y)
    }
}

/// Registers `weight` and `bias` under `vb` (zero; fill with [`super::he_init`]).
pub fn linear(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Linear> {
    let weight = vb.get_with_hints((out_dim, in_dim), "weight", Init::Const(0.0))?;
    let bias = vb.get_with_hints(out_dim, "bias", Init::Const(0.0))?;
    Ok(Linear::new(weight, bias))
}
