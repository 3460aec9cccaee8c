//! A fully connected layer `y = x W^T + b` as a candle custom op over faer's matmul.
//!
//! candle 0.11's CPU matmul goes through the `gemm` crate, whose stable build has no
//! AVX-512 kernels; faer's matmul has them and splits large products over rayon. On this
//! project's shapes faer was 1.1-3x faster (`docs/training-speed.md`). The backward pass is
//! two more faer products (`dx = dy W`, `dW = dy^T x`) and a column sum for `db`, each
//! skipped when its input does not need a gradient.

use super::slice;
use candle_core::{CpuStorage, CustomOp2, CustomOp3, DType, Layout, Result, Shape, Tensor};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Products below this many multiply-adds run on one thread (rayon's fork-join costs more
/// than it saves there).
const PAR_MACS: usize = 1 << 21;

/// `x [R, I]`, `weight [O, I]`, `bias [O]` -> `x W^T + b`, `[R, O]`; f32 CPU tensors.
pub fn linear(x: &Tensor, weight: &Tensor, bias: &Tensor) -> Result<Tensor> {
    apply(x, weight, bias, Linear { elu: None })
}

/// `elu(x W^T + b)` (alpha 1) as one op: the ELU runs in place on the matmul's output and
/// its backward reads that output, so a hidden layer costs one tensor and one graph node
/// instead of two.
pub fn linear_elu(x: &Tensor, weight: &Tensor, bias: &Tensor) -> Result<Tensor> {
    apply(x, weight, bias, Linear { elu: Some(1.0) })
}

/// Plain candle reference for [`linear_elu`].
pub fn linear_elu_plain(x: &Tensor, weight: &Tensor, bias: &Tensor) -> Result<Tensor> {
    linear_plain(x, weight, bias)?.elu(1.0)
}

fn apply(x: &Tensor, weight: &Tensor, bias: &Tensor, op: Linear) -> Result<Tensor> {
    let i = x.dims2()?.1;
    let (o, wi) = weight.dims2()?;
    if wi != i || bias.dims1()? != o {
        candle_core::bail!(
            "linear: x {:?}, weight {:?}, bias {:?} do not fit",
            x.dims(),
            weight.dims(),
            bias.dims()
        );
    }
    for t in [x, weight, bias] {
        if t.dtype() != DType::F32 || !t.device().is_cpu() {
            candle_core::bail!("fast linear supports f32 CPU tensors only");
        }
    }
    x.contiguous()?
        .apply_op3(&weight.contiguous()?, &bias.contiguous()?, op)
}

/// Plain candle reference for [`linear`].
pub fn linear_plain(x: &Tensor, weight: &Tensor, bias: &Tensor) -> Result<Tensor> {
    x.matmul(&weight.t()?)?.broadcast_add(bias)
}

fn par(macs: usize) -> Par {
    let n = rayon::current_num_threads();
    if macs >= PAR_MACS && n > 1 {
        Par::rayon(n)
    } else {
        Par::Seq
    }
}

fn dims2(l: &Layout) -> Result<(usize, usize)> {
    l.shape().dims2()
}

/// The forward op; `elu` is the alpha of a fused ELU on the output.
struct Linear {
    elu: Option<f32>,
}

impl CustomOp3 for Linear {
    fn name(&self) -> &'static str {
        if self.elu.is_some() {
            "linear-elu-faer"
        } else {
            "linear-faer"
        }
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, w, b) = (slice(s1, l1)?, slice(s2, l2)?, slice(s3, l3)?);
        let ((r, i), (o, _)) = (dims2(l1)?, dims2(l2)?);
        let mut y = Vec::with_capacity(r * o);
        for _ in 0..r {
            y.extend_from_slice(b);
        }
        if i > 0 {
            matmul(
                MatMut::from_row_major_slice_mut(&mut y, r, o),
                Accum::Add,
                MatRef::from_row_major_slice(x, r, i),
                MatRef::from_row_major_slice(w, o, i).transpose(),
                1.0f32,
                par(r * i * o),
            );
        }
        if let Some(a) = self.elu {
            super::elu::elu_in_place(&mut y, a);
        }
        Ok((CpuStorage::F32(y), Shape::from((r, o))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        res: &Tensor,
        dy: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let dy = match self.elu {
            Some(a) => super::elu::elu_grad(dy, res, a)?,
            None => dy.contiguous()?,
        };
        let i = x.dim(1)?;
        let o = w.dim(0)?;
        let dx = if x.track_op() {
            Some(dy.apply_op2_no_bwd(w, &InputGrad)?)
        } else {
            None
        };
        let (dw, db) = if w.track_op() || b.track_op() {
            let g = dy.apply_op2_no_bwd(x, &ParamGrad)?;
            (
                Some(g.narrow(0, 0, o * i)?.reshape((o, i))?),
                Some(g.narrow(0, o * i, o)?),
            )
        } else {
            (None, None)
        };
        Ok((dx, dw, db))
    }
}

/// `(dy [R, O], W [O, I]) -> dx = dy W`, `[R, I]`.
struct InputGrad;

impl CustomOp2 for InputGrad {
    fn name(&self) -> &'static str {
        "linear-faer-dx"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (dy, w) = (slice(s1, l1)?, slice(s2, l2)?);
        let ((r, o), (wo, i)) = (dims2(l1)?, dims2(l2)?);
        if wo != o {
            candle_core::bail!("linear backward: dy has {o} columns, weight {wo} rows");
        }
        let mut dx = vec![0f32; r * i];
        if o > 0 {
            matmul(
                MatMut::from_row_major_slice_mut(&mut dx, r, i),
                Accum::Replace,
                MatRef::from_row_major_slice(dy, r, o),
                MatRef::from_row_major_slice(w, o, i),
                1.0f32,
                par(r * i * o),
            );
        }
        Ok((CpuStorage::F32(dx), Shape::from((r, i))))
    }
}

/// `(dy [R, O], x [R, I]) -> [dW = dy^T x (O x I, row-major) | db = column sums of dy (O)]`.
struct ParamGrad;

impl CustomOp2 for ParamGrad {
    fn name(&self) -> &'static str {
        "linear-faer-dw"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (dy, x) = (slice(s1, l1)?, slice(s2, l2)?);
        let ((r, o), (xr, i)) = (dims2(l1)?, dims2(l2)?);
        if xr != r {
            candle_core::bail!("linear backward: dy has {r} rows, x {xr}");
        }
        let mut g = vec![0f32; o * i + o];
        let (dw, db) = g.split_at_mut(o * i);
        if r > 0 {
            matmul(
                MatMut::from_row_major_slice_mut(dw, o, i),
                Accum::Replace,
                MatRef::from_row_major_slice(dy, r, o).transpose(),
                MatRef::from_row_major_slice(x, r, i),
                1.0f32,
                par(r * i * o),
            );
        }
        for row in dy.chunks_exact(o.max(1)) {
            for (d, &v) in db.iter_mut().zip(row) {
                *d += v;
            }
        }
        Ok((CpuStorage::F32(g), Shape::from(o * i + o)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::LinearFn;
    use candle_core::Var;

    fn tensor(dims: &[usize], seed: u32) -> Tensor {
        super::super::testing::tensor(dims, seed, 1.0)
    }

    fn rel_diff(a: &Tensor, b: &Tensor) -> f32 {
        let m = b.abs().unwrap().flatten_all().unwrap().max(0).unwrap();
        super::super::testing::max_abs_diff(a, b) / m.to_scalar::<f32>().unwrap().max(1e-30)
    }

    /// Forward and the three gradients equal plain candle's to float rounding, on a small
    /// shape (one thread), a large one (split over rayon) and a non-contiguous input.
    #[test]
    fn matches_plain_forward_and_gradients() {
        for (r, i, o, transposed) in [
            (3usize, 5usize, 4usize, false),
            (64, 300, 130, false),
            (7, 9, 6, true),
        ] {
            let x = if transposed {
                Var::from_tensor(&tensor(&[i, r], 1)).unwrap()
            } else {
                Var::from_tensor(&tensor(&[r, i], 1)).unwrap()
            };
            let w = Var::from_tensor(&tensor(&[o, i], 2)).unwrap();
            let b = Var::from_tensor(&tensor(&[o], 3)).unwrap();
            let xin = if transposed {
                x.as_tensor().t().unwrap()
            } else {
                x.as_tensor().clone()
            };
            let up = tensor(&[r, o], 4);
            for (fast_fn, plain_fn) in [
                (linear as LinearFn, linear_plain as LinearFn),
                (linear_elu, linear_elu_plain),
            ] {
                let fast = fast_fn(&xin, w.as_tensor(), b.as_tensor()).unwrap();
                let plain = plain_fn(&xin, w.as_tensor(), b.as_tensor()).unwrap();
                assert!(rel_diff(&fast, &plain) < 1e-5, "forward {r}x{i}x{o}");
                let gf = (fast * &up).unwrap().sum_all().unwrap().backward().unwrap();
                let gp = (plain * &up)
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .backward()
                    .unwrap();
                for (name, v) in [("x", &x), ("w", &w), ("b", &b)] {
                    let (a, c) = (gf.get(v).unwrap(), gp.get(v).unwrap());
                    assert_eq!(a.dims(), c.dims(), "d{name}");
                    assert!(
                        rel_diff(a, c) < 1e-5,
                        "d{name} {r}x{i}x{o}: {}",
                        rel_diff(a, c)
                    );
                }
            }
        }
    }

    /// An input that needs no gradient gets none, and the others are still right.
    #[test]
    fn constant_input_gets_no_gradient() {
        let x = tensor(&[4, 3], 5);
        let w = Var::from_tensor(&tensor(&[2, 3], 6)).unwrap();
        let b = Var::from_tensor(&tensor(&[2], 7)).unwrap();
        let y = linear(&x, w.as_tensor(), b.as_tensor()).unwrap();
        let g = y.sum_all().unwrap().backward().unwrap();
        assert!(g.get(&x).is_none());
        // d(sum y)/db = number of rows; d/dW = column sums of x.
        let db: Vec<f32> = g.get(&b).unwrap().to_vec1().unwrap();
        assert_eq!(db, vec![4.0, 4.0]);
        let want: Vec<f32> = x.sum(0).unwrap().to_vec1().unwrap();
        let dw: Vec<Vec<f32>> = g.get(&w).unwrap().to_vec2().unwrap();
        for row in dw {
            for (a, c) in row.iter().zip(&want) {
                assert!((a - c).abs() < 1e-6);
            }
        }
    }
}
