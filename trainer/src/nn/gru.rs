//! GRU cell in PyTorch's layout and gate order (r, u, n).

use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};

use super::{ConvOps, GatesFn, LinearFn};

/// A GRU cell: `r = s(W_ir x + b_ir + W_hr h + b_hr)`, `u = s(W_iu x + b_iu + W_hu h + b_hu)`,
/// `n = tanh(W_in x + b_in + r * (W_hn h + b_hn))`, `h' = (1 - u) * n + u * h`.
#[derive(Clone, Debug)]
pub struct Gru {
    weight_ih: Tensor,
    weight_hh: Tensor,
    bias_ih: Tensor,
    bias_hh: Tensor,
    hidden: usize,
    gates: GatesFn,
    linear: LinearFn,
}

impl Gru {
    /// Wraps existing tensors (`weight_ih [3H, I]`, `weight_hh [3H, H]`, biases `[3H]`).
    pub fn new(
        weight_ih: Tensor,
        weight_hh: Tensor,
        bias_ih: Tensor,
        bias_hh: Tensor,
    ) -> Result<Self> {
        let hidden = weight_hh.dim(1)?;
        Ok(Self {
            weight_ih,
            weight_hh,
            bias_ih,
            bias_hh,
            hidden,
            gates: ConvOps::PLAIN.gru_gates,
            linear: ConvOps::PLAIN.linear,
        })
    }

    /// The same cell with its matmuls and gate arithmetic computed by `ops` (e.g. the
    /// faer-backed linear and the fused gates).
    pub fn with_ops(mut self, ops: ConvOps) -> Self {
        self.gates = ops.gru_gates;
        self.linear = ops.linear;
        self
    }

    /// The same cell with constant weights (see [`super::Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            weight_ih: self.weight_ih.detach(),
            weight_hh: self.weight_hh.detach(),
            bias_ih: self.bias_ih.detach(),
            bias_hh: self.bias_hh.detach(),
            ..self.clone()
        }
    }

    /// Width of the hidden state.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// One step: `x [N, I]`, `h [N, H]` -> `h' [N, H]`.
    pub fn forward(&self, x: &Tensor, h: &Tensor) -> Result<Tensor> {
        let gi = (self.linear)(x, &self.weight_ih, &self.bias_ih)?;
        let gh = (self.linear)(h, &self.weight_hh, &self.bias_hh)?;
        (self.gates)(&gi, &gh, h)
    }
}

/// Registers `weight_ih`, `weight_hh`, `bias_ih`, `bias_hh` under `vb`.
pub fn gru(input: usize, hidden: usize, vb: VarBuilder) -> Result<Gru> {
    let z = Init::Const(0.0);
    Gru::new(
        vb.get_with_hints((3 * hidden, input), "weight_ih", z)?,
        vb.get_with_hints((3 * hidden, hidden), "weight_hh", z)?,
        vb.get_with_hints(3 * hidden, "bias_ih", z)?,
        vb.get_with_hints(3 * hidden, "bias_hh", z)?,
    )
}
