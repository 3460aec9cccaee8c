//! Observation decoder, the encoder mirrored: linear -> `[c2, L2]`, ELU, then for each encoder
//! layer in reverse a nearest upsample back to its input length followed by a circular
//! stride-1 convolution back to its input channels; sigmoid output.
//!
//! Upsample + conv instead of a transposed convolution because candle 0.11's
//! `conv_transpose1d` has no backward pass (docs/design.md §9).

use crate::nn::{conv1d, linear, Conv1d, ConvOps, Linear};
use candle_core::{Result, Tensor};
use candle_nn::{ops::sigmoid, VarBuilder};
use vxs_runtime::{arch::ENC_LAYERS, Arch};

/// `s [N, deter + stoch]` -> `o_hat [N, channels * beams]` in (0, 1); parameters `dec.fc`,
/// `dec.conv{0,1,2}` (`dec.conv0` mirrors `enc.conv2`).
#[derive(Clone, Debug)]
pub struct Decoder {
    fc: Linear,
    /// (target length before the conv, conv) from the deepest layer outwards.
    convs: Vec<(usize, Conv1d)>,
    ops: ConvOps,
    c_last: usize,
    l_last: usize,
    beams: usize,
}

impl Decoder {
    /// Registers the decoder under `vb` (the caller passes `vb.pp("dec")`). Fails if a stride
    /// does not divide its layer's input length (nearest upsampling needs an integer factor).
    pub fn new(arch: &Arch, ops: ConvOps, vb: VarBuilder) -> Result<Self> {
        let last = ENC_LAYERS - 1;
        let c_last = arch.enc_channels[last] as usize;
        let l_last = arch.enc_len_out(last);
        let fc = linear(arch.state(), c_last * l_last, vb.pp("fc"))?.with_ops(ops);
        let mut convs = Vec::with_capacity(ENC_LAYERS);
        for (j, i) in (0..ENC_LAYERS).rev().enumerate() {
            let (l_in, l_out) = (arch.enc_len_in(i), arch.enc_len_out(i));
            if l_in % l_out != 0 {
                candle_core::bail!("decoder: layer {i} length {l_in} is not a multiple of {l_out}");
            }
            let c = conv1d(
                arch.enc_channels[i] as usize,
                arch.enc_in_channels(i),
                arch.enc_kernels[i] as usize,
                1,
                vb.pp(format!("conv{j}")),
            )?;
            convs.push((l_in, c.with_ops(ops)));
        }
        Ok(Self {
            fc,
            convs,
            ops,
            c_last,
            l_last,
            beams: arch.obs_len(),
        })
    }

    /// The same decoder with constant weights ([`crate::nn::Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            fc: self.fc.detached(),
            convs: self.convs.iter().map(|(l, c)| (*l, c.detached())).collect(),
            ..self.clone()
        }
    }

    /// Decodes `s [N, state]` into `[N, channels * beams]` (channel-major).
    pub fn forward(&self, s: &Tensor) -> Result<Tensor> {
        let n = s.dim(0)?;
        let mut x = self
            .fc
            .forward_elu(s)?
            .reshape((n, self.c_last, self.l_last))?;
        let k = self.convs.len();
        for (j, (len, conv)) in self.convs.iter().enumerate() {
            let l = x.dim(2)?;
            // `new` checked that each length divides the next.
            x = if l != *len {
                conv.forward_upsampled(&x, *len / l)?
            } else {
                conv.forward(&x)?
            };
            if j + 1 < k {
                x = (self.ops.elu)(&x)?;
            }
        }
        sigmoid(&x.reshape((n, self.beams))?)
    }
}
