//! The actor: a tanh-squashed diagonal Gaussian over the normalised action `[-1, 1]^2`.
//!
//! `actor.out` gives `2 * action` numbers per state: the pre-tanh mean, then the std
//! pre-activation with `std = softplus(.) + actor_min_std` (docs/tensor-names.md). At
//! deployment the action is `tanh(mean)`.

use crate::nn::{mlp, ConvOps, Mlp};
use crate::rng::{normal, Rng};
use crate::wm::dist::softplus;
use candle_core::{Result, Tensor, D};
use candle_nn::VarBuilder;
use vxs_runtime::Arch;

/// A reparameterised sample from the actor.
#[derive(Clone, Debug)]
pub struct ActorSample {
    /// `tanh(u)` with `u = mean + std * eps`, `[N, action]`.
    pub action: Tensor,
    /// `log pi(action | s)` with the tanh change of variables, `[N]`.
    pub log_prob: Tensor,
}

/// The actor network `actor.*`.
#[derive(Clone, Debug)]
pub struct Actor {
    net: Mlp,
    action: usize,
    min_std: f64,
}

impl Actor {
    /// Registers `fc0..` and `out` under `vb` (pass `vb.pp("actor")`).
    pub fn new(arch: &Arch, vb: VarBuilder) -> Result<Self> {
        let action = arch.action as usize;
        let net = mlp(
            arch.state(),
            arch.head_hidden as usize,
            arch.head_layers as usize,
            2 * action,
            vb,
        )?;
        Ok(Self {
            net,
            action,
            min_std: arch.actor_min_std as f64,
        })
    }

    /// The same actor with its layers computed by `ops`.
    pub fn with_ops(mut self, ops: ConvOps) -> Self {
        self.net = self.net.with_ops(ops);
        self
    }

    /// Pre-tanh mean and std, each `[N, action]`, for states `[N, state]`.
    pub fn dist(&self, feat: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward(feat)?;
        let last = out.rank() - 1;
        let mean = out.narrow(last, 0, self.action)?;
        let std = (softplus(&out.narrow(last, self.action, self.action)?)? + self.min_std)?;
        Ok((mean, std))
    }

    /// The deterministic action `tanh(mean)` (what the robot runs).
    pub fn mode(&self, feat: &Tensor) -> Result<Tensor> {
        self.dist(feat)?.0.tanh()
    }

    /// A reparameterised sample, differentiable in the actor's parameters and in `feat`.
    pub fn sample(&self, feat: &Tensor, rng: &mut Rng) -> Result<ActorSample> {
        let (mean, std) = self.dist(feat)?;
        let eps = normal(rng, mean.shape().clone(), mean.device())?;
        let u = (&mean + (&std * &eps)?)?;
        let action = u.tanh()?;
        // log N(u; mean, std) = -eps^2 / 2 - log std - log(2 pi) / 2, then the Jacobian of
        // tanh: log(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2u)), stable for large |u|.
        let half_log_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let gauss = ((eps.sqr()? * -0.5)? - std.log()?)?.affine(1.0, -half_log_2pi)?;
        let jac = ((u.neg()? - softplus(&u.affine(-2.0, 0.0)?)?)? + std::f64::consts::LN_2)?
            .affine(2.0, 0.0)?;
        let log_prob = (gauss - jac)?.sum(D::Minus1)?;
        Ok(ActorSample { action, log_prob })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::he_init;
    use crate::rng::seeded;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn samples_lie_in_the_box_and_log_prob_matches_a_direct_formula() {
        let dev = Device::Cpu;
        let arch = Arch::TINY;
        let vm = VarMap::new();
        let actor = Actor::new(&arch, VarBuilder::from_varmap(&vm, DType::F32, &dev)).unwrap();
        let mut rng = seeded(3);
        he_init(&vm, &mut rng).unwrap();
        let feat = normal(&mut rng, (64, arch.state()), &dev).unwrap();
        let mut r1 = seeded(7);
        let s = actor.sample(&feat, &mut r1).unwrap();
        let a: Vec<Vec<f32>> = s.action.to_vec2().unwrap();
        assert!(a.iter().flatten().all(|x| x.abs() <= 1.0));
        // Direct, naive formula with the same noise.
        let (mean, std) = actor.dist(&feat).unwrap();
        let mut r2 = seeded(7);
        let eps = normal(&mut r2, mean.shape().clone(), &dev).unwrap();
        let m: Vec<Vec<f32>> = mean.to_vec2().unwrap();
        let sd: Vec<Vec<f32>> = std.to_vec2().unwrap();
        let e: Vec<Vec<f32>> = eps.to_vec2().unwrap();
        let lp: Vec<f32> = s.log_prob.to_vec1().unwrap();
        for i in 0..64 {
            let mut want = 0.0f64;
            for j in 0..2 {
                let (m, sd, e) = (m[i][j] as f64, sd[i][j] as f64, e[i][j] as f64);
                let u = m + sd * e;
                want += -0.5 * e * e - sd.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
                want -= (1.0 - u.tanh().powi(2)).max(1e-30).ln();
            }
            assert!(
                (lp[i] as f64 - want).abs() < 1e-3 * (1.0 + want.abs()),
                "{i}: {} vs {want}",
                lp[i]
            );
        }
        let mode: Vec<Vec<f32>> = actor.mode(&feat).unwrap().to_vec2().unwrap();
        assert!((mode[0][0] - m[0][0].tanh()).abs() < 1e-6);
    }
}
