//! Observation encoder: three circular convolutions with ELU, flatten, linear, ELU.

use crate::nn::{conv1d, linear, Conv1d, ConvOps, Linear};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use vxs_runtime::{arch::ENC_LAYERS, Arch};

/// `o [N, channels * beams]` (channel-major) in [0, 1] -> `e [N, embed]`; parameters
/// `enc.conv{0,1,2}`, `enc.fc`.
#[derive(Clone, Debug)]
pub struct Encoder {
    convs: Vec<Conv1d>,
    ops: ConvOps,
    fc: Linear,
    channels: usize,
    beams: usize,
}

impl Encoder {
    /// Registers the encoder under `vb` (the caller passes `vb.pp("enc")`).
    pub fn new(arch: &Arch, ops: ConvOps, vb: VarBuilder) -> Result<Self> {
        let mut convs = Vec::with_capacity(ENC_LAYERS);
        for i in 0..ENC_LAYERS {
            let c = conv1d(
                arch.enc_in_channels(i),
                arch.enc_channels[i] as usize,
                arch.enc_kernels[i] as usize,
                arch.enc_strides[i] as usize,
                vb.pp(format!("conv{i}")),
            )?;
            convs.push(c.with_ops(ops));
        }
        let fc = linear(arch.enc_flat(), arch.embed as usize, vb.pp("fc"))?.with_ops(ops);
        Ok(Self {
            convs,
            ops,
            fc,
            channels: arch.inputs.channels(),
            beams: arch.beams as usize,
        })
    }

    /// The same encoder with constant weights ([`crate::nn::Linear::detached`]).
    pub fn detached(&self) -> Self {
        Self {
            convs: self.convs.iter().map(Conv1d::detached).collect(),
            fc: self.fc.detached(),
            ..self.clone()
        }
    }

    /// Encodes `o [N, channels * beams]`.
    pub fn forward(&self, obs: &Tensor) -> Result<Tensor> {
        let n = obs.dim(0)?;
        let mut x = obs.reshape((n, self.channels, self.beams))?;
        for c in &self.convs {
            x = (self.ops.elu)(&c.forward(&x)?)?;
        }
        // Channel-major flatten [C, L] -> C * L, as in docs/tensor-names.md.
        let x = x.flatten_from(1)?;
        self.fc.forward_elu(&x)
    }
}
