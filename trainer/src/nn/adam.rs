//! Adam without weight decay, with global-norm gradient clipping.
//!
//! candle's `AdamW` defaults to weight decay 0.01 and candle has no gradient clipping
//! (SPEC section 6), so the optimiser is written here. Parameters are visited in sorted name
//! order so its state can be saved by name and updates are deterministic.

use candle_core::{backprop::GradStore, Result, Tensor, Var};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Adam hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator floor.
    pub eps: f64,
    /// Largest global gradient norm; larger gradients are scaled down to it (paper: 100).
    /// `0` disables clipping.
    pub clip_norm: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            clip_norm: 100.0,
        }
    }
}

/// What one call to [`Adam::step`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StepOutcome {
    /// The parameters were updated; `grad_norm` is the norm before clipping.
    Updated {
        /// Global L2 norm of the gradients before clipping.
        grad_norm: f64,
        /// Whether the gradients were scaled down.
        clipped: bool,
    },
    /// A gradient was NaN or infinite: nothing was changed.
    NonFinite,
}

/// Adam over every variable of a [`VarMap`].
pub struct Adam {
    cfg: AdamConfig,
    names: Vec<String>,
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    t: u64,
}

impl Adam {
    /// An optimiser over all variables currently in `varmap`.
    pub fn new(varmap: &VarMap, cfg: AdamConfig) -> Result<Self> {
        Self::new_filtered(varmap, cfg, |_| true)
    }

    /// An optimiser over the variables of `varmap` whose name passes `keep` (e.g. only the
    /// world model's, when the actor and critic live in the same map).
    pub fn new_filtered(
        varmap: &VarMap,
        cfg: AdamConfig,
        keep: impl Fn(&str) -> bool,
    ) -> Result<Self> {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::msg("poisoned varmap"))?;
        let mut named: Vec<(String, Var)> = data
            .iter()
            .filter(|(k, _)| keep(k))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let mut m = Vec::with_capacity(named.len());
        let mut v = Vec::with_capacity(named.len());
        for (_, var) in &named {
            m.push(var.zeros_like()?);
            v.push(var.zeros_like()?);
        }
        let (names, vars) = named.into_iter().unzip();
        Ok(Self {
            cfg,
            names,
            vars,
            m,
            v,
            t: 0,
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &AdamConfig {
        &self.cfg
    }

    /// Changes the learning rate.
    pub fn set_lr(&mut self, lr: f64) {
        self.cfg.lr = lr;
    }

    /// Number of updates applied so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// Global L2 norm of the gradients of the optimised variables (missing ones count 0).
    pub fn grad_norm(&self, grads: &GradStore) -> Result<f64> {
        let mut sq = 0f64;
        for var in &self.vars {
            if let Some(g) = grads.get(var.as_tensor()) {
                sq += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
            }
        }
        Ok(sq.sqrt())
    }

    /// Clips the gradients to the configured global norm and applies one Adam update.
    /// Variables without a gradient are left alone (their moments too).
    pub fn step(&mut self, grads: &GradStore) -> Result<StepOutcome> {
        let norm = self.grad_norm(grads)?;
        if !norm.is_finite() {
            return Ok(StepOutcome::NonFinite);
        }
        let clip = self.cfg.clip_norm;
        let clipped = clip > 0.0 && norm > clip;
        let scale = if clipped { clip / (norm + 1e-6) } else { 1.0 };
        self.t += 1;
        let (b1, b2) = (self.cfg.beta1, self.cfg.beta2);
        let bc1 = 1.0 - b1.powi(self.t as i32);
        let bc2 = 1.0 - b2.powi(self.t as i32);
        for i in 0..self.vars.len() {
            let Some(g) = grads.get(self.vars[i].as_tensor()) else {
                continue;
            };
            let g = if clipped {
                g.affine(scale, 0.0)?
            } else {
                g.clone()
            };
            let m = ((&self.m[i] * b1)? + (&g * (1.0 - b1))?)?;
            let v = ((&self.v[i] * b2)? + (g.sqr()? * (1.0 - b2))?)?;
            let denom = ((&v / bc2)?.sqrt()? + self.cfg.eps)?;
            let upd = ((&m / bc1)? / denom)?;
            let theta = (self.vars[i].as_tensor() - (upd * self.cfg.lr)?)?;
            self.vars[i].set(&theta)?;
            self.m[i] = m;
            self.v[i] = v;
        }
        Ok(StepOutcome::Updated {
            grad_norm: norm,
            clipped,
        })
    }

    /// The moment estimates by name (`m.<param>`, `v.<param>`), for a checkpoint.
    pub fn state(&self) -> HashMap<String, Tensor> {
        let mut out = HashMap::new();
        for (i, n) in self.names.iter().enumerate() {
            out.insert(format!("m.{n}"), self.m[i].clone());
            out.insert(format!("v.{n}"), self.v[i].clone());
        }
        out
    }

    /// Restores the moments saved by [`Adam::state`] and the step count.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, steps: u64) -> Result<()> {
        for (i, n) in self.names.iter().enumerate() {
            for (prefix, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}.{n}");
                let t = state.get(&key).ok_or_else(|| {
                    candle_core::Error::msg(format!("optimiser state lacks {key}"))
                })?;
                if t.shape() != slot.shape() {
                    candle_core::bail!(
                        "optimiser state {key}: shape {:?}, expected {:?}",
                        t.shape(),
                        slot.shape()
                    );
                }
                *slot = t.clone();
            }
        }
        self.t = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    /// One step of Adam from zero moments moves each parameter by `lr * sign(g)` (up to eps);
    /// the reference is the Adam update rule evaluated by hand.
    #[test]
    fn first_step_and_clipping() -> Result<()> {
        let vm = VarMap::new();
        let w = vm.get(
            (2,),
            "w",
            candle_nn::Init::Const(1.0),
            DType::F32,
            &Device::Cpu,
        )?;
        let mut opt = Adam::new(
            &vm,
            AdamConfig {
                lr: 0.1,
                clip_norm: 1.0,
                ..Default::default()
            },
        )?;
        // loss = 300 * w0 - 400 * w1: gradient norm 500, clipped to 1.
        let coef = Tensor::new(&[300f32, -400.0], &Device::Cpu)?;
        let loss = (&w * &coef)?.sum_all()?;
        let out = opt.step(&loss.backward()?)?;
        assert!(
            matches!(out, StepOutcome::Updated { clipped: true, grad_norm } if (grad_norm - 500.0).abs() < 1e-3)
        );
        let w: Vec<f32> = w.to_vec1()?;
        assert!(
            (w[0] - 0.9).abs() < 1e-5 && (w[1] - 1.1).abs() < 1e-5,
            "{w:?}"
        );
        Ok(())
    }

    #[test]
    fn non_finite_gradient_changes_nothing() -> Result<()> {
        let vm = VarMap::new();
        let w = vm.get(
            (2,),
            "w",
            candle_nn::Init::Const(1.0),
            DType::F32,
            &Device::Cpu,
        )?;
        let mut opt = Adam::new(&vm, AdamConfig::default())?;
        let loss = (&w * f64::NAN)?.sum_all()?;
        assert_eq!(opt.step(&loss.backward()?)?, StepOutcome::NonFinite);
        assert_eq!(w.to_vec1::<f32>()?, vec![1.0, 1.0]);
        assert_eq!(opt.steps(), 0);
        Ok(())
    }
}
