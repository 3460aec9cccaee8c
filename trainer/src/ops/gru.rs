//! The GRU cell's gate arithmetic as one fused candle custom op.
//!
//! With plain candle ops one GRU step after its two matmuls is 15 graph nodes (six narrows,
//! two sigmoids, a tanh, adds and products), each a fresh `[N, H]` tensor forward and
//! several more backward. The RSSM runs this step T times per world-model update and H
//! times per behaviour update, so on small batches the per-op overhead dominated
//! (docs/training-speed.md). Here the forward is one pass over `[N, H]` and the backward
//! one more, recomputing the gates from the saved pre-activations.

use super::slice;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor};
use candle_nn::ops::sigmoid;
use rayon::prelude::*;

use super::math::{sigmoid as sig, tanh, vectorised};

/// Rows per parallel chunk are chosen so a chunk holds at least this many hidden units.
const CHUNK_ELEMS: usize = 1 << 14;

/// `h' = (1 - u) n + u h` with `r = s(gi_r + gh_r)`, `u = s(gi_u + gh_u)`,
/// `n = tanh(gi_n + r gh_n)`: PyTorch's GRU cell after its matmuls, gates in the order
/// (r, u, n). `gi = W_ih x + b_ih` and `gh = W_hh h + b_hh` are `[N, 3H]`, `h` is `[N, H]`;
/// f32 CPU tensors.
pub fn gru_gates(gi: &Tensor, gh: &Tensor, h: &Tensor) -> Result<Tensor> {
    let (n, hd) = h.dims2()?;
    for (name, t) in [("gi", gi), ("gh", gh)] {
        if t.dims2()? != (n, 3 * hd) {
            candle_core::bail!(
                "gru gates: {name} is {:?}, want [{n}, {}]",
                t.dims(),
                3 * hd
            );
        }
    }
    for t in [gi, gh, h] {
        if t.dtype() != DType::F32 || !t.device().is_cpu() {
            candle_core::bail!("fused gru gates support f32 CPU tensors only");
        }
    }
    gi.contiguous()?
        .apply_op3(&gh.contiguous()?, &h.contiguous()?, GruGates { hidden: hd })
}

/// Plain candle reference for [`gru_gates`].
pub fn gru_gates_plain(gi: &Tensor, gh: &Tensor, h: &Tensor) -> Result<Tensor> {
    let hd = h.dim(1)?;
    let r = sigmoid(&(gi.narrow(1, 0, hd)? + gh.narrow(1, 0, hd)?)?)?;
    let u = sigmoid(&(gi.narrow(1, hd, hd)? + gh.narrow(1, hd, hd)?)?)?;
    let n = (gi.narrow(1, 2 * hd, hd)? + (r * gh.narrow(1, 2 * hd, hd)?)?)?.tanh()?;
    // h' = n + u * (h - n) == (1 - u) * n + u * h
    &n + (u * (h - &n)?)?
}

struct GruGates {
    hidden: usize,
}

/// Backward: inputs `[gi | gh]` (`[N, 6H]`), `h`, `dh'`; output `[dgi | dgh | dh]`
/// (`[N, 7H]`).
struct GruGatesBwd {
    hidden: usize,
}

/// The gates of one unit: `(r, u, n)`.
#[inline(always)]
fn gates(gi: [f32; 3], gh: [f32; 3]) -> (f32, f32, f32) {
    let r = sig(gi[0] + gh[0]);
    let u = sig(gi[1] + gh[1]);
    let n = tanh(gi[2] + r * gh[2]);
    (r, u, n)
}

// The row loops take every value as an argument (see `ops::elu`): a value read through a
// captured reference keeps LLVM from vectorising them.

/// `out [rows, hd]` = the new state `n + u (h - n)` from `gi, gh [rows, 3 hd]`, `h [rows, hd]`.
#[inline(always)]
fn gates_rows(out: &mut [f32], gi: &[f32], gh: &[f32], h: &[f32], hd: usize) {
    for (((o, gi), gh), h) in out
        .chunks_exact_mut(hd)
        .zip(gi.chunks_exact(3 * hd))
        .zip(gh.chunks_exact(3 * hd))
        .zip(h.chunks_exact(hd))
    {
        let (gir, rest) = gi.split_at(hd);
        let (giu, gin) = rest.split_at(hd);
        let (ghr, rest) = gh.split_at(hd);
        let (ghu, ghn) = rest.split_at(hd);
        for j in 0..hd {
            let (_, u, n) = gates([gir[j], giu[j], gin[j]], [ghr[j], ghu[j], ghn[j]]);
            o[j] = n + u * (h[j] - n);
        }
    }
}

/// `dgi, dgh [rows, 3 hd]` and `dh [rows, hd]` from `gg [rows, 6 hd]` (`[gi | gh]`), `h`
/// and the output gradient `dy [rows, hd]`.
#[inline(always)]
fn gates_grad_rows(
    dgi: &mut [f32],
    dgh: &mut [f32],
    dh: &mut [f32],
    gg: &[f32],
    h: &[f32],
    dy: &[f32],
    hd: usize,
) {
    for (((((dgi, dgh), dh), gg), h), dy) in dgi
        .chunks_exact_mut(3 * hd)
        .zip(dgh.chunks_exact_mut(3 * hd))
        .zip(dh.chunks_exact_mut(hd))
        .zip(gg.chunks_exact(6 * hd))
        .zip(h.chunks_exact(hd))
        .zip(dy.chunks_exact(hd))
    {
        let (gi, gh) = gg.split_at(3 * hd);
        for j in 0..hd {
            let (ghn, hj, g) = (gh[2 * hd + j], h[j], dy[j]);
            let (r, u, n) = gates(
                [gi[j], gi[hd + j], gi[2 * hd + j]],
                [gh[j], gh[hd + j], ghn],
            );
            // h' = n + u (h - n)
            dh[j] = g * u;
            let du = g * (hj - n) * u * (1.0 - u);
            let dn = g * (1.0 - u) * (1.0 - n * n);
            let dr = dn * ghn * r * (1.0 - r);
            dgi[j] = dr;
            dgi[hd + j] = du;
            dgi[2 * hd + j] = dn;
            dgh[j] = dr;
            dgh[hd + j] = du;
            dgh[2 * hd + j] = dn * r;
        }
    }
}

fn rows_per_chunk(hidden: usize) -> usize {
    (CHUNK_ELEMS / hidden.max(1)).max(1)
}

impl CustomOp3 for GruGates {
    fn name(&self) -> &'static str {
        "gru-gates-fused"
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
        let (gi, gh, h) = (slice(s1, l1)?, slice(s2, l2)?, slice(s3, l3)?);
        let hd = self.hidden;
        if hd == 0 || gi.len() != 3 * h.len() || gh.len() != gi.len() {
            candle_core::bail!("gru gates: inconsistent input lengths");
        }
        let rows = rows_per_chunk(hd);
        let mut out = vec![0f32; h.len()];
        out.par_chunks_mut(rows * hd)
            .zip(gi.par_chunks(rows * 3 * hd))
            .zip(gh.par_chunks(rows * 3 * hd).zip(h.par_chunks(rows * hd)))
            .for_each(|((out, gi), (gh, h))| {
                vectorised(
                    #[inline(always)]
                    || gates_rows(out, gi, gh, h, hd),
                )
            });
        Ok((CpuStorage::F32(out), l3.shape().clone()))
    }

    fn bwd(
        &self,
        gi: &Tensor,
        gh: &Tensor,
        h: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let hd = self.hidden;
        let g = Tensor::cat(&[gi, gh], 1)?.apply_op3_no_bwd(
            &h.contiguous()?,
            &grad.contiguous()?,
            &GruGatesBwd { hidden: hd },
        )?;
        // `g` is `[dgi | dgh | dh]` block after block, so each part is a contiguous
        // range of its storage: no copies.
        let n = h.elem_count();
        let rows = n / hd.max(1);
        let dgi = g.narrow(0, 0, 3 * n)?.reshape((rows, 3 * hd))?;
        let dgh = g.narrow(0, 3 * n, 3 * n)?.reshape((rows, 3 * hd))?;
        let dh = g.narrow(0, 6 * n, n)?.reshape(h.shape())?;
        Ok((Some(dgi), Some(dgh), Some(dh)))
    }
}

impl CustomOp3 for GruGatesBwd {
    fn name(&self) -> &'static str {
        "gru-gates-fused-bwd"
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
        let (gg, h, dy) = (slice(s1, l1)?, slice(s2, l2)?, slice(s3, l3)?);
        let hd = self.hidden;
        if hd == 0 || gg.len() != 6 * h.len() || dy.len() != h.len() {
            candle_core::bail!("gru gates backward: inconsistent input lengths");
        }
        let rows = rows_per_chunk(hd);
        let n = h.len();
        let mut out = vec![0f32; 7 * n];
        let (dgi, rest) = out.split_at_mut(3 * n);
        let (dgh, dh) = rest.split_at_mut(3 * n);
        dgi.par_chunks_mut(rows * 3 * hd)
            .zip(dgh.par_chunks_mut(rows * 3 * hd))
            .zip(dh.par_chunks_mut(rows * hd))
            .zip(gg.par_chunks(rows * 6 * hd))
            .zip(h.par_chunks(rows * hd).zip(dy.par_chunks(rows * hd)))
            .for_each(|((((dgi, dgh), dh), gg), (h, dy))| {
                vectorised(
                    #[inline(always)]
                    || gates_grad_rows(dgi, dgh, dh, gg, h, dy, hd),
                )
            });
        Ok((CpuStorage::F32(out), Shape::from(7 * n)))
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{max_abs_diff, tensor};
    use super::*;
    use candle_core::{Device, Var};

    /// The AVX2 copies of the row loops give the same bits as the plain ones.
    #[test]
    fn vectorised_loops_equal_the_plain_ones_bit_for_bit() {
        let (rows, hd) = (5, 37);
        let v = |n: usize, k: f32| -> Vec<f32> {
            (0..n).map(|i| ((i as f32) * k).sin() * 6.0).collect()
        };
        let (gi, gh, h, dy) = (
            v(rows * 3 * hd, 0.31),
            v(rows * 3 * hd, 0.17),
            v(rows * hd, 0.7),
            v(rows * hd, 1.3),
        );
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        let (mut o1, mut o2) = (vec![0f32; rows * hd], vec![0f32; rows * hd]);
        gates_rows(&mut o1, &gi, &gh, &h, hd);
        vectorised(|| gates_rows(&mut o2, &gi, &gh, &h, hd));
        assert_eq!(bits(&o1), bits(&o2));
        let gg: Vec<f32> = gi
            .chunks(3 * hd)
            .zip(gh.chunks(3 * hd))
            .flat_map(|(a, b)| a.iter().chain(b).copied())
            .collect();
        let (mut g1, mut g2) = (vec![0f32; 7 * rows * hd], vec![0f32; 7 * rows * hd]);
        for (g, vec) in [(&mut g1, false), (&mut g2, true)] {
            let (dgi, rest) = g.split_at_mut(3 * rows * hd);
            let (dgh, dh) = rest.split_at_mut(3 * rows * hd);
            if vec {
                vectorised(|| gates_grad_rows(dgi, dgh, dh, &gg, &h, &dy, hd));
            } else {
                gates_grad_rows(dgi, dgh, dh, &gg, &h, &dy, hd);
            }
        }
        assert_eq!(bits(&g1), bits(&g2));
    }

    /// Forward and all three gradients equal plain candle's to float rounding, for a shape
    /// split over several parallel chunks (n * hd above CHUNK_ELEMS) and a ragged one.
    #[test]
    fn matches_plain_forward_and_gradients() {
        for (n, hd) in [(3usize, 5usize), (200, 130)] {
            let gi = Var::from_tensor(&tensor(&[n, 3 * hd], 1, 6.0)).unwrap();
            let gh = Var::from_tensor(&tensor(&[n, 3 * hd], 2, 6.0)).unwrap();
            let h = Var::from_tensor(&tensor(&[n, hd], 3, 2.0)).unwrap();
            let w = tensor(&[n, hd], 4, 1.0);
            let fast = gru_gates(gi.as_tensor(), gh.as_tensor(), h.as_tensor()).unwrap();
            let plain = gru_gates_plain(gi.as_tensor(), gh.as_tensor(), h.as_tensor()).unwrap();
            assert!(max_abs_diff(&fast, &plain) < 1e-6, "forward {n}x{hd}");
            let gf = (fast * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let gp = (plain * &w).unwrap().sum_all().unwrap().backward().unwrap();
            for (name, v) in [("gi", &gi), ("gh", &gh), ("h", &h)] {
                let (a, b) = (gf.get(v).unwrap(), gp.get(v).unwrap());
                assert_eq!(a.dims(), b.dims());
                assert!(
                    max_abs_diff(a, b) < 1e-6,
                    "d{name} {n}x{hd}: {}",
                    max_abs_diff(a, b)
                );
            }
        }
    }

    /// The analytic gradient against central finite differences of the forward (f64 sums
    /// of the f32 outputs), on a few coordinates of each input.
    #[test]
    fn gradients_match_finite_differences() {
        let (n, hd) = (2usize, 4usize);
        let base = [
            tensor(&[n, 3 * hd], 5, 3.0),
            tensor(&[n, 3 * hd], 6, 3.0),
            tensor(&[n, hd], 7, 2.0),
        ];
        let w = tensor(&[n, hd], 8, 1.0);
        let loss = |t: &[Tensor; 3]| -> f64 {
            let y = gru_gates(&t[0], &t[1], &t[2]).unwrap();
            let (y, w) = (y.to_vec2::<f32>().unwrap(), w.to_vec2::<f32>().unwrap());
            y.iter()
                .flatten()
                .zip(w.iter().flatten())
                .map(|(a, b)| *a as f64 * *b as f64)
                .sum()
        };
        let vars: Vec<Var> = base.iter().map(|t| Var::from_tensor(t).unwrap()).collect();
        let y = gru_gates(
            vars[0].as_tensor(),
            vars[1].as_tensor(),
            vars[2].as_tensor(),
        )
        .unwrap();
        let grads = (y * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let eps = 1e-2f32;
        for (k, v) in vars.iter().enumerate() {
            let g: Vec<f32> = grads
                .get(v)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            for idx in [0usize, 3, g.len() - 1] {
                let shift = |d: f32| {
                    let mut t = base.clone();
                    let mut flat: Vec<f32> = t[k].flatten_all().unwrap().to_vec1().unwrap();
                    flat[idx] += d;
                    t[k] = Tensor::from_vec(flat, t[k].dims(), &Device::Cpu).unwrap();
                    loss(&t)
                };
                let fd = (shift(eps) - shift(-eps)) / (2.0 * eps as f64);
                assert!(
                    (fd - g[idx] as f64).abs() < 2e-3,
                    "input {k} index {idx}: fd {fd} vs analytic {}",
                    g[idx]
                );
            }
        }
    }
}
