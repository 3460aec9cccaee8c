//! The design's conv encoder (docs/design.md §5) + mirrored decoder as a stand-alone VAE-shaped autoencoder, used
//! only to benchmark the fast ops against plain candle and PyTorch
//! (`benches/train_ops.rs`, `benches/reference/torch_conv_vae.py`); the world model proper
//! lives in `crate::wm`.
//!
//! Encoder: conv 1->32 k5 s2, ELU; 32->64 k5 s2, ELU; 64->128 k3 s1, ELU (360 -> 180 -> 90
//! -> 90); flatten 11520; linear -> 256. Decoder: linear 256 -> 11520, ELU, view 128 x 90;
//! conv 128->64 k3, ELU; upsample x2 + conv 64->32 k5, ELU; upsample x2 + conv 32->1 k5;
//! sigmoid; MSE against the input. All convolutions are circular.

use candle_core::{backprop::GradStore, DType, Device, Result, Tensor, Var};

use super::{conv1d, elu};

/// Which implementation of conv / ELU the model uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpsBackend {
    /// Plain candle ops (`Tensor::conv1d` over a circularly padded copy, `Tensor::elu`, ...).
    Plain,
    /// The custom ops of [`crate::ops`].
    Fast,
}

/// One conv layer: weight `[O, C, K]`, bias `[O]`, stride, upsample factor before it.
struct Conv {
    w: Var,
    b: Var,
    stride: usize,
    up: usize,
}

/// One linear layer: weight `[out, in]`, bias `[out]`.
struct Linear {
    w: Var,
    b: Var,
}

/// The benchmark autoencoder (see the module docs for the layers).
pub struct ConvVae {
    enc: [Conv; 3],
    enc_lin: Linear,
    dec_lin: Linear,
    dec: [Conv; 3],
}

/// Multiplications-accumulates per sample of one forward pass, layer by layer
/// (`(name, macs)`); a forward+backward costs three times this (forward, input grad,
/// weight grad), minus the first layer's input gradient.
pub fn conv_vae_macs() -> Vec<(&'static str, u64)> {
    vec![
        ("enc conv1 1->32 k5 s2", 32 * 5 * 180),
        ("enc conv2 32->64 k5 s2", 64 * 32 * 5 * 90),
        ("enc conv3 64->128 k3", 128 * 64 * 3 * 90),
        ("enc linear 11520->256", 11520 * 256),
        ("dec linear 256->11520", 256 * 11520),
        ("dec conv1 128->64 k3", 64 * 128 * 3 * 90),
        ("dec up2+conv 64->32 k5", 32 * 64 * 5 * 180),
        ("dec up2+conv 32->1 k5", 32 * 5 * 360),
    ]
}

/// Deterministic uniform values in [-1, 1) from a splitmix64 stream.
fn uniform(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

/// He-uniform weights of the given shape (fan-in = product of all but the first dim).
fn he(shape: &[usize], seed: u64, dev: &Device) -> Result<Var> {
    let n: usize = shape.iter().product();
    let bound = (6.0 / (n / shape[0]) as f32).sqrt();
    let v = uniform(n, seed).into_iter().map(|u| u * bound).collect();
    Var::from_tensor(&Tensor::from_vec(v, shape, dev)?)
}

fn zeros(n: usize, dev: &Device) -> Result<Var> {
    Var::zeros(n, DType::F32, dev)
}

impl Conv {
    fn new(o: usize, c: usize, k: usize, stride: usize, up: usize, seed: u64) -> Result<Self> {
        let dev = Device::Cpu;
        Ok(Self {
            w: he(&[o, c, k], seed, &dev)?,
            b: zeros(o, &dev)?,
            stride,
            up,
        })
    }

    fn forward(&self, x: &Tensor, be: OpsBackend) -> Result<Tensor> {
        let (w, b) = (self.w.as_tensor(), Some(self.b.as_tensor()));
        match (be, self.up) {
            (OpsBackend::Fast, 1) => conv1d::conv1d_circular(x, w, b, self.stride),
            (OpsBackend::Fast, up) => conv1d::upsample_conv1d_circular(x, w, b, up),
            (OpsBackend::Plain, 1) => conv1d::conv1d_circular_plain(x, w, b, self.stride),
            (OpsBackend::Plain, up) => conv1d::upsample_conv1d_circular_plain(x, w, b, up),
        }
    }
}

impl Linear {
    fn new(out: usize, inp: usize, seed: u64) -> Result<Self> {
        let dev = Device::Cpu;
        Ok(Self {
            w: he(&[out, inp], seed, &dev)?,
            b: zeros(out, &dev)?,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        x.matmul(&self.w.as_tensor().t()?)?
            .broadcast_add(self.b.as_tensor())
    }
}

fn act(x: &Tensor, be: OpsBackend) -> Result<Tensor> {
    match be {
        OpsBackend::Fast => elu::elu(x, 1.0),
        OpsBackend::Plain => elu::elu_plain(x, 1.0),
    }
}

impl ConvVae {
    /// Builds the model with deterministic He-uniform weights from `seed` and zero biases.
    pub fn new(seed: u64) -> Result<Self> {
        let s = |i: u64| seed.wrapping_mul(1000).wrapping_add(i);
        Ok(Self {
            enc: [
                Conv::new(32, 1, 5, 2, 1, s(1))?,
                Conv::new(64, 32, 5, 2, 1, s(2))?,
                Conv::new(128, 64, 3, 1, 1, s(3))?,
            ],
            enc_lin: Linear::new(256, 11520, s(4))?,
            dec_lin: Linear::new(11520, 256, s(5))?,
            dec: [
                Conv::new(64, 128, 3, 1, 1, s(6))?,
                Conv::new(32, 64, 5, 1, 2, s(7))?,
                Conv::new(1, 32, 5, 1, 2, s(8))?,
            ],
        })
    }

    /// All trainable variables, in a fixed order.
    pub fn vars(&self) -> Vec<&Var> {
        let mut v = Vec::new();
        for c in self.enc.iter().chain(&self.dec) {
            v.extend([&c.w, &c.b]);
        }
        for l in [&self.enc_lin, &self.dec_lin] {
            v.extend([&l.w, &l.b]);
        }
        v
    }

    /// Reconstruction-MSE loss for scans `obs` (`[N, 1, 360]`, values in [0, 1]).
    pub fn loss(&self, obs: &Tensor, be: OpsBackend) -> Result<Tensor> {
        let n = obs.dim(0)?;
        let mut h = obs.clone();
        for c in &self.enc {
            h = act(&c.forward(&h, be)?, be)?;
        }
        let e = self.enc_lin.forward(&h.flatten_from(1)?)?;
        let mut d = act(&self.dec_lin.forward(&e)?, be)?.reshape((n, 128, 90))?;
        d = act(&self.dec[0].forward(&d, be)?, be)?;
        d = act(&self.dec[1].forward(&d, be)?, be)?;
        let recon = candle_nn::ops::sigmoid(&self.dec[2].forward(&d, be)?)?;
        (recon - obs)?.sqr()?.mean_all()
    }

    /// Forward + backward: returns the loss value and the gradients.
    pub fn forward_backward(&self, obs: &Tensor, be: OpsBackend) -> Result<(f32, GradStore)> {
        let loss = self.loss(obs, be)?;
        let grads = loss.backward()?;
        Ok((loss.to_scalar::<f32>()?, grads))
    }
}

/// Deterministic scan-like observations `[n, 1, 360]` in [0, 1] (smooth range profiles).
pub fn synthetic_scans(n: usize, seed: u64) -> Result<Tensor> {
    let u = uniform(n * 3, seed);
    let mut v = Vec::with_capacity(n * 360);
    for s in 0..n {
        let (a, ph, f) = (
            u[3 * s],
            u[3 * s + 1] * 3.1,
            1.0 + (u[3 * s + 2] + 1.0) * 2.0,
        );
        for j in 0..360 {
            let t = j as f32 * std::f32::consts::PI / 180.0;
            v.push((0.5 + 0.3 * a * (f * t + ph).sin()).clamp(0.0, 1.0));
        }
    }
    Tensor::from_vec(v, (n, 1, 360), &Device::Cpu)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_and_plain_models_agree() {
        // Batch 1: candle 0.11.1's plain conv1d gradients are wrong for batch > 1.
        let m = ConvVae::new(3).unwrap();
        let obs = synthetic_scans(1, 4).unwrap();
        let (lf, gf) = m.forward_backward(&obs, OpsBackend::Fast).unwrap();
        let (lp, gp) = m.forward_backward(&obs, OpsBackend::Plain).unwrap();
        assert!((lf - lp).abs() < 1e-5 * lp.abs().max(1.0), "{lf} vs {lp}");
        for v in m.vars() {
            let (a, b) = (
                gf.get(v.as_tensor()).unwrap(),
                gp.get(v.as_tensor()).unwrap(),
            );
            let scale = b
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
            let d = d.to_scalar::<f32>().unwrap();
            assert!(d <= 1e-3 * scale + 1e-7, "grad diff {d} (scale {scale})");
        }
    }
}
