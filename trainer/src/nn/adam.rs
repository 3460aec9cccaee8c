//! Adam without weight decay, with global-norm gradient clipping.
//!
//! candle's `AdamW` defaults to weight decay 0.01 and candle has no gradient clipping
//! (docs/design.md §9), so the optimiser is written here. Parameters are visited in sorted name
//! order so its state can be saved by name and updates are deterministic.

use candle_core::{backprop::GradStore, CpuStorage, InplaceOp2, Layout, Result, Tensor, Var};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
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
///
/// The update of one parameter is a single pass over its weights, gradient and moments (an
/// in-place candle op); the moments are plain vectors. It does the same f32 operations in
/// the same order as the update written with candle's tensor ops (kept in the tests as the
/// reference), which allocated about ten tensors per parameter: a third of the optimiser
/// step PyTorch's fused Adam needs was all this cost at the paper's model size.
pub struct Adam {
    cfg: AdamConfig,
    names: Vec<String>,
    vars: Vec<Var>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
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
            m.push(vec![0f32; var.elem_count()]);
            v.push(vec![0f32; var.elem_count()]);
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
                let g = g.contiguous()?;
                let (storage, layout) = g.storage_and_layout();
                let candle_core::Storage::Cpu(cpu) = &*storage else {
                    candle_core::bail!("adam: gradients must live on the CPU");
                };
                sq += sum_sq(crate::ops::slice(cpu, layout)?);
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
        let k = AdamKernel {
            scale: if clipped { Some(scale as f32) } else { None },
            b1: b1 as f32,
            one_minus_b1: (1.0 - b1) as f32,
            b2: b2 as f32,
            one_minus_b2: (1.0 - b2) as f32,
            inv_bc1: (1.0 / bc1) as f32,
            inv_bc2: (1.0 / bc2) as f32,
            eps: self.cfg.eps as f32,
            lr: self.cfg.lr as f32,
        };
        for i in 0..self.vars.len() {
            let Some(g) = grads.get(self.vars[i].as_tensor()) else {
                continue;
            };
            let g = g.contiguous()?;
            let op = AdamOp {
                k,
                m: RefCell::new(&mut self.m[i]),
                v: RefCell::new(&mut self.v[i]),
            };
            self.vars[i].as_tensor().inplace_op2(&g, &op)?;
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
            let shape = self.vars[i].shape().clone();
            let dev = self.vars[i].device();
            for (prefix, data) in [("m", &self.m[i]), ("v", &self.v[i])] {
                // Same length as the variable by construction; from_vec cannot fail then.
                if let Ok(t) = Tensor::from_vec(data.clone(), shape.clone(), dev) {
                    out.insert(format!("{prefix}.{n}"), t);
                }
            }
        }
        out
    }

    /// Restores the moments saved by [`Adam::state`] and the step count.
    pub fn load_state(&mut self, state: &HashMap<String, Tensor>, steps: u64) -> Result<()> {
        // Everything is checked before anything changes, so a bad state leaves the moments
        // as they were.
        let read = |key: String, var: &Var| -> Result<Vec<f32>> {
            let t = state
                .get(&key)
                .ok_or_else(|| candle_core::Error::msg(format!("optimiser state lacks {key}")))?;
            if t.shape() != var.shape() {
                candle_core::bail!(
                    "optimiser state {key}: shape {:?}, expected {:?}",
                    t.shape(),
                    var.shape()
                );
            }
            t.flatten_all()?
                .to_dtype(candle_core::DType::F32)?
                .to_vec1()
        };
        let loaded = self
            .names
            .iter()
            .zip(&self.vars)
            .map(|(n, var)| Ok((read(format!("m.{n}"), var)?, read(format!("v.{n}"), var)?)))
            .collect::<Result<Vec<_>>>()?;
        (self.m, self.v) = loaded.into_iter().unzip();
        self.t = steps;
        Ok(())
    }
}

/// `sum x^2` in f64 with four partial sums (a fixed order, so the norm is deterministic).
fn sum_sq(x: &[f32]) -> f64 {
    let mut acc = [0f64; 4];
    let mut chunks = x.chunks_exact(4);
    for c in &mut chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += v as f64 * v as f64;
        }
    }
    let tail: f64 = chunks
        .remainder()
        .iter()
        .map(|&v| v as f64 * v as f64)
        .sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The scalars of one step, as f32 the way candle's `affine` rounds them.
#[derive(Clone, Copy)]
struct AdamKernel {
    /// The clipping factor, when the gradients are clipped.
    scale: Option<f32>,
    b1: f32,
    one_minus_b1: f32,
    b2: f32,
    one_minus_b2: f32,
    inv_bc1: f32,
    inv_bc2: f32,
    eps: f32,
    lr: f32,
}

impl AdamKernel {
    /// One parameter's update. Each line is one of the tensor ops the reference update in
    /// the tests performs (`x * c` there is `affine(c, 0)`, i.e. `x * c + 0`).
    #[inline(always)]
    fn run(self, theta: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        for (((p, &g), m), v) in theta.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            let g = match self.scale {
                Some(s) => g * s + 0.0,
                None => g,
            };
            let mi = (*m * self.b1 + 0.0) + (g * self.one_minus_b1 + 0.0);
            let vi = (*v * self.b2 + 0.0) + ((g * g) * self.one_minus_b2 + 0.0);
            let denom = (vi * self.inv_bc2 + 0.0).sqrt() * 1.0 + self.eps;
            let upd = (mi * self.inv_bc1 + 0.0) / denom;
            *p -= upd * self.lr + 0.0;
            *m = mi;
            *v = vi;
        }
    }
}

/// The in-place update of one variable (`inplace_op2(var, grad)`); the moments are
/// borrowed for the call.
struct AdamOp<'a> {
    k: AdamKernel,
    m: RefCell<&'a mut Vec<f32>>,
    v: RefCell<&'a mut Vec<f32>>,
}

impl InplaceOp2 for AdamOp<'_> {
    fn name(&self) -> &'static str {
        "adam-step"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        let g = crate::ops::slice(s2, l2)?;
        let theta = crate::ops::slice_mut(s1, l1)?;
        let mut m = self.m.borrow_mut();
        let mut v = self.v.borrow_mut();
        if g.len() != theta.len() || m.len() != theta.len() || v.len() != theta.len() {
            candle_core::bail!(
                "adam: {} weights, {} gradients, {} / {} moments",
                theta.len(),
                g.len(),
                m.len(),
                v.len()
            );
        }
        let k = self.k;
        crate::ops::math::vectorised(
            #[inline(always)]
            || k.run(theta, g, &mut m[..], &mut v[..]),
        );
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

    /// The variable `name` of `vm`.
    fn var(vm: &VarMap, name: &str) -> Var {
        vm.data().lock().unwrap()[name].clone()
    }

    /// The update as it was written with candle's tensor ops (one fresh tensor per op), for
    /// variables `vars` with moments `m`, `v` at step `t`, gradients scaled by `scale`.
    #[allow(clippy::too_many_arguments)]
    fn reference_step(
        cfg: &AdamConfig,
        vars: &[Var],
        m: &mut [Tensor],
        v: &mut [Tensor],
        grads: &GradStore,
        t: u64,
        scale: Option<f64>,
    ) -> Result<()> {
        let (b1, b2) = (cfg.beta1, cfg.beta2);
        let bc1 = 1.0 - b1.powi(t as i32);
        let bc2 = 1.0 - b2.powi(t as i32);
        for i in 0..vars.len() {
            let Some(g) = grads.get(vars[i].as_tensor()) else {
                continue;
            };
            let g = match scale {
                Some(s) => g.affine(s, 0.0)?,
                None => g.clone(),
            };
            let mi = ((&m[i] * b1)? + (&g * (1.0 - b1))?)?;
            let vi = ((&v[i] * b2)? + (g.sqr()? * (1.0 - b2))?)?;
            let denom = ((&vi / bc2)?.sqrt()? + cfg.eps)?;
            let upd = ((&mi / bc1)? / denom)?;
            let theta = (vars[i].as_tensor() - (upd * cfg.lr)?)?;
            vars[i].set(&theta)?;
            m[i] = mi;
            v[i] = vi;
        }
        Ok(())
    }

    /// The fused in-place update gives the same bits as the tensor-op update, clipped and
    /// not, over several steps (so the moments are compared too, through the weights), and
    /// its saved moments are the reference's.
    #[test]
    fn fused_update_equals_the_tensor_op_update_bit_for_bit() -> Result<()> {
        let dev = Device::Cpu;
        let init = crate::ops::testing::tensor(&[7, 13], 1, 2.0);
        let bias = crate::ops::testing::tensor(&[13], 2, 2.0);
        let make = || -> Result<(VarMap, Vec<Var>)> {
            let vm = VarMap::new();
            vm.get((7, 13), "w", candle_nn::Init::Const(0.0), DType::F32, &dev)?;
            vm.get(13, "b", candle_nn::Init::Const(0.0), DType::F32, &dev)?;
            let (w, b) = (var(&vm, "w"), var(&vm, "b"));
            w.set(&init)?;
            b.set(&bias)?;
            Ok((vm, vec![b, w]))
        };
        let cfg = AdamConfig {
            lr: 1e-2,
            clip_norm: 5.0,
            ..Default::default()
        };
        let (vm, fused_vars) = make()?;
        let mut opt = Adam::new(&vm, cfg)?;
        let (_vm2, ref_vars) = make()?;
        let mut m: Vec<Tensor> = ref_vars
            .iter()
            .map(|v| v.zeros_like())
            .collect::<Result<_>>()?;
        let mut v = m.clone();
        let x = crate::ops::testing::tensor(&[5, 7], 3, 4.0);
        let mut clipped_seen = [false, false];
        for step in 1..=6u64 {
            // A loss whose gradient changes with the weights; every other step it is scaled
            // up so that clipping happens.
            let gain = if step % 2 == 0 { 50.0 } else { 0.01 };
            let loss = |vars: &[Var]| -> Result<Tensor> {
                let y = x
                    .matmul(vars[1].as_tensor())?
                    .broadcast_add(vars[0].as_tensor())?;
                y.tanh()?.sqr()?.sum_all()? * gain
            };
            let gf = loss(&fused_vars)?.backward()?;
            let gr = loss(&ref_vars)?.backward()?;
            let out = opt.step(&gf)?;
            let StepOutcome::Updated { grad_norm, clipped } = out else {
                panic!("step {step}: {out:?}");
            };
            clipped_seen[clipped as usize] = true;
            let scale = clipped.then(|| cfg.clip_norm / (grad_norm + 1e-6));
            reference_step(&cfg, &ref_vars, &mut m, &mut v, &gr, step, scale)?;
            for (a, b) in fused_vars.iter().zip(&ref_vars) {
                let (a, b): (Vec<f32>, Vec<f32>) =
                    (a.flatten_all()?.to_vec1()?, b.flatten_all()?.to_vec1()?);
                let same = a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits());
                assert!(same, "step {step}: {a:?} vs {b:?}");
            }
        }
        assert_eq!(clipped_seen, [true, true], "both branches ran");
        let state = opt.state();
        for (i, name) in ["b", "w"].iter().enumerate() {
            for (prefix, want) in [("m", &m[i]), ("v", &v[i])] {
                let got = &state[&format!("{prefix}.{name}")];
                assert_eq!(got.shape(), want.shape());
                let (g, w): (Vec<f32>, Vec<f32>) = (
                    got.flatten_all()?.to_vec1()?,
                    want.flatten_all()?.to_vec1()?,
                );
                assert!(g.iter().zip(&w).all(|(x, y)| x.to_bits() == y.to_bits()));
            }
        }
        Ok(())
    }

    /// A saved state loads back into a fresh optimiser, which then takes the same step; a
    /// state with a wrong shape is refused and changes nothing.
    #[test]
    fn state_round_trips_and_bad_state_is_refused() -> Result<()> {
        let dev = Device::Cpu;
        let run = |opt: &mut Adam, w: &Var| -> Result<()> {
            let loss = (w.as_tensor().sqr()? * 3.0)?.sum_all()?;
            opt.step(&loss.backward()?)?;
            Ok(())
        };
        let vm = VarMap::new();
        vm.get(4, "w", candle_nn::Init::Const(0.5), DType::F32, &dev)?;
        let w = var(&vm, "w");
        let mut opt = Adam::new(&vm, AdamConfig::default())?;
        run(&mut opt, &w)?;
        run(&mut opt, &w)?;
        let (state, steps, weights) = (opt.state(), opt.steps(), w.as_tensor().copy()?);
        run(&mut opt, &w)?;
        let want: Vec<f32> = w.to_vec1()?;

        let vm2 = VarMap::new();
        vm2.get(4, "w", candle_nn::Init::Const(0.0), DType::F32, &dev)?;
        let w2 = var(&vm2, "w");
        w2.set(&weights)?;
        let mut opt2 = Adam::new(&vm2, AdamConfig::default())?;
        let mut bad = state.clone();
        bad.insert("v.w".into(), Tensor::zeros(3, DType::F32, &dev)?);
        assert!(opt2.load_state(&bad, steps).is_err());
        assert_eq!(opt2.steps(), 0);
        opt2.load_state(&state, steps)?;
        run(&mut opt2, &w2)?;
        assert_eq!(w2.to_vec1::<f32>()?, want);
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
