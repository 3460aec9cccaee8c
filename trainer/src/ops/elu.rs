//! ELU as one fused candle custom op (candle's own `Tensor::elu` backward builds about six
//! full-size temporaries: masks, products, sums).

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::math::{expm1_nonpositive, vectorised};
use super::slice;

/// Elements per parallel chunk (large enough to amortise rayon's overhead).
const CHUNK: usize = 1 << 15;

/// `elu(x) = x` for `x > 0`, `alpha * (exp(x) - 1)` otherwise; f32 CPU tensors, any shape.
/// The backward pass reuses the output: `d/dx = 1` if `x > 0`, else `y + alpha`.
pub fn elu(x: &Tensor, alpha: f32) -> Result<Tensor> {
    if x.dtype() != DType::F32 || !x.device().is_cpu() {
        candle_core::bail!("fast elu supports f32 CPU tensors only");
    }
    if !(alpha > 0.0 && alpha.is_finite()) {
        // With alpha <= 0 the sign of y no longer tells which branch x took.
        candle_core::bail!("fast elu needs a finite alpha > 0, got {alpha}");
    }
    x.contiguous()?.apply_op1(Elu { alpha })
}

/// Plain candle reference for [`elu`].
pub fn elu_plain(x: &Tensor, alpha: f32) -> Result<Tensor> {
    x.elu(alpha as f64)
}

struct Elu {
    alpha: f32,
}

/// `(dy, y) -> dx`.
struct EluBwd {
    alpha: f32,
}

// The loops take every value as an argument: a scalar read through a captured reference
// may alias the output slice, and LLVM then leaves the loop scalar.

/// `elu(x)`, branch-free so that the loops calling it vectorise (NaN takes the second arm
/// and stays NaN).
#[inline(always)]
fn elu1(x: f32, a: f32) -> f32 {
    let neg = a * expm1_nonpositive(if x > 0.0 { 0.0 } else { x });
    if x > 0.0 {
        x
    } else {
        neg
    }
}

/// `y = elu(x)`.
#[inline(always)]
fn elu_slice(y: &mut [f32], x: &[f32], a: f32) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y = elu1(x, a);
    }
}

/// `dx = dy * elu'(x)` from the output `y`.
#[inline(always)]
fn elu_grad_slice(dx: &mut [f32], dy: &[f32], y: &[f32], a: f32) {
    for ((dx, &dy), &y) in dx.iter_mut().zip(dy).zip(y) {
        *dx = if y > 0.0 { dy } else { dy * (y + a) };
    }
}

/// `y <- elu(y)` in place over both cores (the fused linear layer's output).
pub(crate) fn elu_in_place(y: &mut [f32], a: f32) {
    y.par_chunks_mut(CHUNK).for_each(|y| {
        vectorised(
            #[inline(always)]
            || elu_slice_in_place(y, a),
        )
    });
}

/// [`elu_slice`] writing over its input.
#[inline(always)]
fn elu_slice_in_place(y: &mut [f32], a: f32) {
    for y in y.iter_mut() {
        *y = elu1(*y, a);
    }
}

/// `dy * elu'(x)` from the ELU's output `y` (the backward of [`elu`] and of the fused
/// linear layer).
pub(crate) fn elu_grad(dy: &Tensor, y: &Tensor, alpha: f32) -> Result<Tensor> {
    dy.contiguous()?
        .apply_op2_no_bwd(&y.contiguous()?, &EluBwd { alpha })
}

impl CustomOp1 for Elu {
    fn name(&self) -> &'static str {
        "elu-fused"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = slice(s, l)?;
        let a = self.alpha;
        let mut y = vec![0f32; x.len()];
        y.par_chunks_mut(CHUNK)
            .zip(x.par_chunks(CHUNK))
            .for_each(|(y, x)| {
                vectorised(
                    #[inline(always)]
                    || elu_slice(y, x, a),
                )
            });
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, y: &Tensor, dy: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(elu_grad(dy, y, self.alpha)?))
    }
}

impl CustomOp2 for EluBwd {
    fn name(&self) -> &'static str {
        "elu-fused-bwd"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (dy, y) = (slice(s1, l1)?, slice(s2, l2)?);
        if dy.len() != y.len() {
            candle_core::bail!(
                "elu backward: {} gradients for {} outputs",
                dy.len(),
                y.len()
            );
        }
        let a = self.alpha;
        let mut dx = vec![0f32; y.len()];
        dx.par_chunks_mut(CHUNK)
            .zip(dy.par_chunks(CHUNK).zip(y.par_chunks(CHUNK)))
            .for_each(|(dx, (dy, y))| {
                vectorised(
                    #[inline(always)]
                    || elu_grad_slice(dx, dy, y, a),
                )
            });
        Ok((CpuStorage::F32(dx), l1.shape().clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn matches_plain_forward_and_gradient() {
        let v: Vec<f32> = (0..2001)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) / 9.0)
            .collect();
        let x = Var::from_tensor(&Tensor::from_vec(v, (3, 667), &Device::Cpu).unwrap()).unwrap();
        let r = Tensor::from_vec(
            (0..2001).map(|i| (i % 7) as f32 - 3.0).collect::<Vec<_>>(),
            (3, 667),
            &Device::Cpu,
        )
        .unwrap();
        for alpha in [1.0f32, 0.5] {
            let yf = elu(x.as_tensor(), alpha).unwrap();
            let yp = elu_plain(x.as_tensor(), alpha).unwrap();
            let d = (&yf - &yp).unwrap().abs().unwrap().max_all().unwrap();
            assert!(d.to_scalar::<f32>().unwrap() < 1e-6);
            let gf = (yf * &r).unwrap().sum_all().unwrap().backward().unwrap();
            let gp = (yp * &r).unwrap().sum_all().unwrap().backward().unwrap();
            let (gf, gp) = (
                gf.get(x.as_tensor()).unwrap(),
                gp.get(x.as_tensor()).unwrap(),
            );
            let d = (gf - gp).unwrap().abs().unwrap().max_all().unwrap();
            assert!(d.to_scalar::<f32>().unwrap() < 1e-5);
        }
    }

    #[test]
    fn vectorised_loops_equal_the_plain_ones_bit_for_bit() {
        let mut x: Vec<f32> = (0..4099).map(|i| (i as f32 - 3000.0) * 0.037).collect();
        x.extend([
            f32::NAN,
            -0.0,
            0.0,
            -1e-30,
            -0.35,
            -88.5,
            -1e30,
            f32::NEG_INFINITY,
        ]);
        let dy: Vec<f32> = x.iter().map(|v| (v * 1.7).sin()).collect();
        let a = 0.7;
        let (mut y1, mut y2) = (vec![0f32; x.len()], vec![0f32; x.len()]);
        elu_slice(&mut y1, &x, a);
        vectorised(|| elu_slice(&mut y2, &x, a));
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&y1), bits(&y2));
        assert!(y1[4099].is_nan(), "NaN must propagate");
        let (mut d1, mut d2) = (vec![0f32; x.len()], vec![0f32; x.len()]);
        elu_grad_slice(&mut d1, &dy, &y1, a);
        vectorised(|| elu_grad_slice(&mut d2, &dy, &y1, a));
        assert_eq!(bits(&d1), bits(&d2));
    }

    #[test]
    fn rejects_bad_alpha_and_dtype() {
        let x = Tensor::zeros(4, DType::F32, &Device::Cpu).unwrap();
        assert!(elu(&x, 0.0).is_err());
        assert!(elu(&x, f32::NAN).is_err());
        assert!(elu(&x.to_dtype(DType::F64).unwrap(), 1.0).is_err());
    }
}
