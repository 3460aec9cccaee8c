//! 1D convolution with circular padding: a LiDAR scan wraps at 360 degrees.

use candle_core::{Result, Tensor};
use candle_nn::{Init, VarBuilder};

/// Circular 1D convolution: `x [N, C_in, L]`, `w [C_out, C_in, K]`, optional `b [C_out]`,
/// giving `[N, C_out, ceil(L / stride)]`, where output `j` reads input positions
/// `j * stride - K/2 + i (mod L)` for `i = 0..K` (the contract in `docs/tensor-names.md`).
///
/// This is the world model's hot op, kept as one free function with plain candle ops (pad by
/// concatenating the wrapped ends, then `Tensor::conv1d`) so a faster implementation with the
/// same signature can replace it.
pub fn conv1d_circular(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    stride: usize,
) -> Result<Tensor> {
    let (_n, c_in, len) = x.dims3()?;
    let (c_out, wc_in, k) = w.dims3()?;
    if c_in != wc_in || stride == 0 || k == 0 || len == 0 {
        candle_core::bail!(
            "conv1d_circular: input [_, {c_in}, {len}], kernel [{c_out}, {wc_in}, {k}], stride {stride}"
        );
    }
    let n_out = len.div_ceil(stride);
    let left = k / 2;
    // Last input index (before wrapping) that the last output reads, plus one.
    let end = ((n_out - 1) * stride + k) as isize - left as isize;
    let right = end - len as isize;
    if left > len || right > len as isize {
        candle_core::bail!("conv1d_circular: kernel {k} wider than the signal {len}");
    }
    let mut parts = Vec::with_capacity(3);
    if left > 0 {
        parts.push(x.narrow(2, len - left, left)?);
    }
    if right >= 0 {
        parts.push(x.clone());
        if right > 0 {
            parts.push(x.narrow(2, 0, right as usize)?);
        }
    } else {
        // A large stride never reads the tail.
        parts.push(x.narrow(2, 0, (len as isize + right) as usize)?);
    }
    let xp = if parts.len() == 1 {
        parts.remove(0)
    } else {
        Tensor::cat(&parts, 2)?
    };
    // candle 0.11's conv1d backward gives a wrong input gradient for batch > 1 (found by the
    // finite-difference test), while batch 1 is right. So the padded sequences are laid end
    // to end as one batch-1 signal; each one's length is rounded up to a multiple of the
    // stride so every sequence's outputs start on the output grid.
    let n = xp.dim(0)?;
    let lp = xp.dim(2)?.div_ceil(stride) * stride;
    let xp = if lp > xp.dim(2)? {
        xp.pad_with_zeros(2, 0, lp - xp.dim(2)?)?
    } else {
        xp
    };
    let flat = xp
        .transpose(0, 1)?
        .contiguous()?
        .reshape((1, c_in, n * lp))?;
    let y = flat.conv1d(w, 0, stride, 1, 1)?;
    let per = lp / stride;
    let m = y.dim(2)?;
    let y = if m < n * per {
        y.pad_with_zeros(2, 0, n * per - m)?
    } else {
        y.narrow(2, 0, n * per)?
    };
    let y = y
        .reshape((c_out, n, per))?
        .narrow(2, 0, n_out)?
        .transpose(0, 1)?
        .contiguous()?;
    match b {
        Some(b) => y.broadcast_add(&b.reshape((1, c_out, 1))?),
        None => Ok(y),
    }
}

/// Signature of the circular convolution hot op (see [`conv1d_circular`]); the last
/// argument is the stride (or, for an upsampling convolution, the upsampling factor).
pub type ConvFn = fn(&Tensor, &Tensor, Option<&Tensor>, usize) -> Result<Tensor>;

/// Nearest-neighbour upsampling by `up` along the last axis, then a stride-1
/// [`conv1d_circular`] (plain candle ops; the reference for the fused fast op).
pub fn upsample_conv1d_circular(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    up: usize,
) -> Result<Tensor> {
    let l = x.dim(2)?;
    let xu = match up {
        0 => candle_core::bail!("upsample factor must be >= 1"),
        1 => x.clone(),
        _ => x.upsample_nearest1d(l * up)?,
    };
    conv1d_circular(&xu, w, b, 1)
}

fn elu_plain(x: &Tensor) -> Result<Tensor> {
    x.elu(1.0)
}

/// The implementations of the trainer's hot ops, swapped as a set (`world_model.conv_op`):
/// the conv VAE's convolutions, ELU, fully connected layers and the GRU's gates.
#[derive(Clone, Copy, Debug)]
pub struct ConvOps {
    /// Circular convolution with a stride.
    pub conv: ConvFn,
    /// Upsampling by an integer factor followed by a stride-1 circular convolution.
    pub upsample_conv: ConvFn,
    /// ELU with alpha 1.
    pub elu: fn(&Tensor) -> Result<Tensor>,
    /// The GRU cell after its matmuls (`crate::ops::gru::gru_gates`' contract).
    pub gru_gates: GatesFn,
    /// `(x [R, I], weight [O, I], bias [O]) -> x W^T + b` (`crate::ops::linear::linear`).
    pub linear: LinearFn,
    /// The same followed by ELU with alpha 1 (`crate::ops::linear::linear_elu`).
    pub linear_elu: LinearFn,
}

/// `(x [R, I], weight [O, I], bias [O]) -> [R, O]`.
pub type LinearFn = fn(&Tensor, &Tensor, &Tensor) -> Result<Tensor>;

/// `(gi [N, 3H], gh [N, 3H], h [N, H]) -> h' [N, H]`.
pub type GatesFn = fn(&Tensor, &Tensor, &Tensor) -> Result<Tensor>;

impl ConvOps {
    /// Plain candle ops (the reference).
    pub const PLAIN: ConvOps = ConvOps {
        conv: conv1d_circular,
        upsample_conv: upsample_conv1d_circular,
        elu: elu_plain,
        gru_gates: crate::ops::gru::gru_gates_plain,
        linear: crate::ops::linear::linear_plain,
        linear_elu: crate::ops::linear::linear_elu_plain,
    };
}

/// A circular 1D convolution layer (`weight [out_ch, in_ch, k]`, `bias [out_ch]`).
#[derive(Clone, Debug)]
pub struct Conv1d {
    weight: Tensor,
    bias: Tensor,
    stride: usize,
    ops: ConvOps,
}

impl Conv1d {
    /// Wraps existing tensors; the forward pass uses [`conv1d_circular`].
    pub fn new(weight: Tensor, bias: Tensor, stride: usize) -> Self {
        Self {
            weight,
            bias,
            stride,
            ops: ConvOps::PLAIN,
        }
    }

    /// The same layer computed by other implementations of the ops' contracts.
    pub fn with_ops(mut self, ops: ConvOps) -> Self {
        self.ops = ops;
        self
    }

    /// The same layer with constant weights (see [`super::Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            weight: self.weight.detach(),
            bias: self.bias.detach(),
            ..self.clone()
        }
    }

    /// The weight `[out_ch, in_ch, k]`.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The stride.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Applies the layer to `x [N, in_ch, L]`, giving `[N, out_ch, ceil(L / stride)]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        (self.ops.conv)(x, &self.weight, Some(&self.bias), self.stride)
    }

    /// Upsamples `x [N, in_ch, L]` by `up` (nearest) and applies the layer with stride 1,
    /// giving `[N, out_ch, L * up]`.
    pub fn forward_upsampled(&self, x: &Tensor, up: usize) -> Result<Tensor> {
        (self.ops.upsample_conv)(x, &self.weight, Some(&self.bias), up)
    }
}

/// Registers `weight` and `bias` under `vb` (zero; fill with [`super::he_init`]).
pub fn conv1d(
    in_ch: usize,
    out_ch: usize,
    kernel: usize,
    stride: usize,
    vb: VarBuilder,
) -> Result<Conv1d> {
    let weight = vb.get_with_hints((out_ch, in_ch, kernel), "weight", Init::Const(0.0))?;
    let bias = vb.get_with_hints(out_ch, "bias", Init::Const(0.0))?;
    Ok(Conv1d::new(weight, bias, stride))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// Direct evaluation of the contract formula.
    fn reference(x: &[f32], w: &[f32], k: usize, stride: usize) -> Vec<f32> {
        let len = x.len();
        (0..len.div_ceil(stride))
            .map(|j| {
                (0..k)
                    .map(|i| {
                        let p = (j * stride + i + len - k / 2) % len;
                        x[p] * w[i]
                    })
                    .sum()
            })
            .collect()
    }

    #[test]
    fn matches_the_contract_formula() -> Result<()> {
        let dev = Device::Cpu;
        for &(len, k, stride) in &[(12, 5, 2), (12, 3, 1), (11, 4, 3), (10, 1, 4), (9, 6, 2)] {
            let x: Vec<f32> = (0..len)
                .map(|i| (i as f32 * 0.7).sin() + i as f32 * 0.1)
                .collect();
            let w: Vec<f32> = (0..k).map(|i| 1.0 + i as f32 * 0.5).collect();
            let xt = Tensor::from_vec(x.clone(), (1, 1, len), &dev)?;
            let wt = Tensor::from_vec(w.clone(), (1, 1, k), &dev)?;
            let y: Vec<f32> = conv1d_circular(&xt, &wt, None, stride)?
                .flatten_all()?
                .to_vec1()?;
            let r = reference(&x, &w, k, stride);
            assert_eq!(y.len(), r.len(), "len {len} k {k} s {stride}");
            for (a, b) in y.iter().zip(&r) {
                assert!(
                    (a - b).abs() < 1e-5,
                    "{a} vs {b} (len {len} k {k} s {stride})"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn wraps_around() -> Result<()> {
        // A single spike at position 0 must show up at the far end through the left pad.
        let dev = Device::Cpu;
        let mut x = vec![0f32; 8];
        x[0] = 1.0;
        let xt = Tensor::from_vec(x, (1, 1, 8), &dev)?;
        let wt = Tensor::from_vec(vec![1f32, 2.0, 3.0], (1, 1, 3), &dev)?;
        let y: Vec<f32> = conv1d_circular(&xt, &wt, None, 1)?
            .flatten_all()?
            .to_vec1()?;
        assert_eq!(y, vec![2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0]);
        Ok(())
    }
}
