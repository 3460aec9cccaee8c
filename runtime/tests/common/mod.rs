//! Shared by the runtime's integration tests: a plain-loop f32 reference of one policy step
//! written straight from `docs/tensor-names.md` (PyTorch layouts, no re-layout, no faer),
//! and seeded scan generators.
#![allow(dead_code)]

use vxs_runtime::{Arch, ModelWriter};

/// Reference network over the writer's PyTorch-layout tensors.
pub struct Reference<'a> {
    pub w: &'a ModelWriter,
    pub a: Arch,
}

/// Everything one reference step produces.
#[derive(Clone, Debug)]
pub struct RefStep {
    pub action: [f32; 2],
    pub z: Vec<f32>,
    pub post_std: Vec<f32>,
    pub h_next: Vec<f32>,
    pub surprise: Option<f32>,
    pub reward: Option<f32>,
    pub cont: Option<f32>,
}

fn elu(x: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        x.exp_m1()
    }
}

fn softplus(x: f32) -> f32 {
    if x > 20.0 {
        x
    } else {
        x.exp().ln_1p()
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

impl<'a> Reference<'a> {
    pub fn new(w: &'a ModelWriter) -> Self {
        Reference { w, a: *w.arch() }
    }

    fn t(&self, name: &str) -> &[f32] {
        self.w
            .tensor(name)
            .unwrap_or_else(|| panic!("missing {name}"))
    }

    /// `y = W x + b`, W `[out, in]` row-major.
    pub fn linear(&self, name: &str, x: &[f32]) -> Vec<f32> {
        let w = self.t(&format!("{name}.weight"));
        let b = self.t(&format!("{name}.bias"));
        let inp = x.len();
        assert_eq!(w.len(), b.len() * inp, "{name}");
        (0..b.len())
            .map(|o| {
                let mut acc = b[o];
                for i in 0..inp {
                    acc += w[o * inp + i] * x[i];
                }
                acc
            })
            .collect()
    }

    /// Circular conv, input channel-major `[c_in][len]`, output `[c_out][len_out]`.
    fn conv(&self, layer: usize, x: &[f32], len: usize) -> (Vec<f32>, usize) {
        let a = &self.a;
        let c_in = a.enc_in_channels(layer);
        let c_out = a.enc_channels[layer] as usize;
        let k = a.enc_kernels[layer] as usize;
        let s = a.enc_strides[layer] as usize;
        let len_out = len.div_ceil(s);
        let w = self.t(&format!("enc.conv{layer}.weight"));
        let b = self.t(&format!("enc.conv{layer}.bias"));
        let mut y = vec![0.0; c_out * len_out];
        for o in 0..c_out {
            for j in 0..len_out {
                let mut acc = b[o];
                for c in 0..c_in {
                    for i in 0..k {
                        let pos = (j * s + i + len * k - k / 2) % len;
                        acc += w[(o * c_in + c) * k + i] * x[c * len + pos];
                    }
                }
                y[o * len_out + j] = elu(acc);
            }
        }
        (y, len_out)
    }

    pub fn mlp(&self, prefix: &str, x: &[f32]) -> Vec<f32> {
        let mut v = x.to_vec();
        for i in 0..self.a.head_layers {
            v = self
                .linear(&format!("{prefix}.fc{i}"), &v)
                .into_iter()
                .map(elu)
                .collect();
        }
        self.linear(&format!("{prefix}.out"), &v)
    }

    /// `(mean, std)` of the posterior or prior MLP.
    fn latent(&self, prefix: &str, x: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let hid: Vec<f32> = self
            .linear(&format!("{prefix}.fc0"), x)
            .into_iter()
            .map(elu)
            .collect();
        let out = self.linear(&format!("{prefix}.out"), &hid);
        let st = self.a.stoch as usize;
        let mean = out[..st].to_vec();
        let std = out[st..]
            .iter()
            .map(|&v| softplus(v) + self.a.latent_min_std)
            .collect();
        (mean, std)
    }

    pub fn gru(&self, h: &[f32], x: &[f32]) -> Vec<f32> {
        let d = h.len();
        let lin = |w: &str, b: &str, v: &[f32]| -> Vec<f32> {
            let w = self.t(w);
            let b = self.t(b);
            (0..3 * d)
                .map(|o| b[o] + (0..v.len()).map(|i| w[o * v.len() + i] * v[i]).sum::<f32>())
                .collect()
        };
        let gi = lin("gru.weight_ih", "gru.bias_ih", x);
        let gh = lin("gru.weight_hh", "gru.bias_hh", h);
        (0..d)
            .map(|j| {
                let r = sigmoid(gi[j] + gh[j]);
                let u = sigmoid(gi[d + j] + gh[d + j]);
                let n = (gi[2 * d + j] + r * gh[2 * d + j]).tanh();
                (1.0 - u) * n + u * h[j]
            })
            .collect()
    }

    /// One step (Algorithm 1): returns the action etc. and the next `h`.
    pub fn step(&self, h: &[f32], scan: &[f32]) -> RefStep {
        let a = &self.a;
        let max = a.max_range;
        let o: Vec<f32> = scan
            .iter()
            .map(|&r| {
                if r.is_nan() {
                    0.0
                } else {
                    r.clamp(0.0, max) / max
                }
            })
            .collect();
        let mut x = o;
        let mut len = a.beams as usize;
        for layer in 0..3 {
            let (y, l) = self.conv(layer, &x, len);
            x = y;
            len = l;
        }
        // x is [c2][l2] channel-major: exactly PyTorch's flatten order.
        let e: Vec<f32> = self.linear("enc.fc", &x).into_iter().map(elu).collect();
        let he: Vec<f32> = h.iter().chain(&e).copied().collect();
        let (z, post_std) = self.latent("post", &he);
        let s: Vec<f32> = h.iter().chain(&z).copied().collect();
        let act = self.mlp("actor", &s);
        let action = [act[0].tanh(), act[1].tanh()];
        let heads = self.w.heads();
        let surprise = heads.prior.then(|| {
            let (pm, ps) = self.latent("prior", h);
            (0..z.len())
                .map(|i| {
                    let (mq, sq, mp, sp) = (z[i], post_std[i], pm[i], ps[i]);
                    (sp / sq).ln() + (sq * sq + (mq - mp) * (mq - mp)) / (2.0 * sp * sp) - 0.5
                })
                .sum()
        });
        let reward = heads.reward.then(|| self.mlp("reward", &s)[0]);
        let cont = heads.cont.then(|| sigmoid(self.mlp("cont", &s)[0]));
        let za: Vec<f32> = z.iter().chain(&action).copied().collect();
        let h_next = self.gru(h, &za);
        RefStep {
            action,
            z,
            post_std,
            h_next,
            surprise,
            reward,
            cont,
        }
    }

    /// Imagined roll-out from `h`: `(reward, cont, action)` per step.
    pub fn imagine(&self, h: &[f32], k: usize) -> Vec<(f32, f32, [f32; 2])> {
        let mut h = h.to_vec();
        let mut out = Vec::new();
        for _ in 0..k {
            let (z, _) = self.latent("prior", &h);
            let s: Vec<f32> = h.iter().chain(&z).copied().collect();
            let r = self.mlp("reward", &s)[0];
            let c = sigmoid(self.mlp("cont", &s)[0]);
            let act = self.mlp("actor", &s);
            let a = [act[0].tanh(), act[1].tanh()];
            let za: Vec<f32> = z.iter().chain(&a).copied().collect();
            h = self.gru(&h, &za);
            out.push((r, c, a));
        }
        out
    }
}

/// Seeded scans in metres: smooth rooms with some noise, sometimes beyond max range.
pub fn scans(seed: u32, n: usize, beams: usize) -> Vec<Vec<f32>> {
    let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    let mut next = move || {
        s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (s >> 8) as f32 / (1u32 << 24) as f32
    };
    (0..n)
        .map(|_| {
            let base = 0.5 + 4.0 * next();
            let phase = std::f32::consts::TAU * next();
            (0..beams)
                .map(|i| {
                    let t = i as f32 * std::f32::consts::TAU / beams as f32;
                    (base + 1.5 * (2.0 * t + phase).sin() + 0.3 * next()).max(0.05) * (1.0 + next())
                })
                .collect()
        })
        .collect()
}

/// `max |x - r| / max(max |r|, 1e-3)`.
pub fn rel_err(x: &[f32], r: &[f32]) -> f32 {
    assert_eq!(x.len(), r.len());
    let diff = x
        .iter()
        .zip(r)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    let scale = r.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
    diff / scale
}

/// A deliberately small architecture so byte-by-byte mutation tests stay fast.
pub const MICRO: Arch = Arch {
    beams: 360,
    enc_channels: [2, 2, 2],
    enc_kernels: [5, 3, 3],
    enc_strides: [2, 2, 1],
    embed: 4,
    deter: 4,
    stoch: 2,
    latent_hidden: 4,
    head_hidden: 4,
    head_layers: 1,
    action: 2,
    latent_min_std: 0.1,
    actor_min_std: 0.1,
    max_range: 5.0,
    v_max: 0.5,
    w_max: 1.0,
    inputs: vxs_runtime::Inputs::Scan,
    shield: false,
};
