//! Circular 1D convolution as candle custom ops whose forward and both backward products are
//! faer matmuls; nearest-neighbour upsampling followed by one is built on it in polyphase form.
//!
//! Layouts (all row-major f32): `x` is `[N, C, L]`, `w` is `[O, C, K]` (so also a row-major
//! `[O, C*K]` matrix), `y` is `[N, O, Lo]`. For a block of `G` samples we gather a cheap
//! im2col matrix `cols[C*K(+1), G*Lo]` (row `c*K + i`, column `g*Lo + j` holds the input tap
//! read by output `j` of sample `g` through kernel tap `i`; the optional extra row of ones
//! yields the bias gradient from the same matmul). Then
//! - forward: `Y[O, G*Lo] = W[O, C*K] * cols`, scattered into `y`;
//! - input gradient: `dcols[C*K, G*Lo] = W^T * dY`, scatter-added back through the taps;
//! - weight (and bias) gradient: `dW[O, C*K(+1)] = sum_blocks dY * cols^T`.
//!
//! Blocks run in parallel on rayon (faer runs sequentially inside a block); the weight
//! gradient sums fixed-size blocks in a fixed order, so results do not depend on the number
//! of threads or on scheduling.

use super::slice;
use candle_core::{CpuStorage, CustomOp2, CustomOp3, DType, Layout, Result, Shape, Tensor};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Samples per block in the forward and input-gradient passes (the matmul's column count is
/// `BLOCK * Lo`; 8 x 90 x 192 floats of im2col fit in L2).
const BLOCK: usize = 8;
/// Samples per block of the weight gradient. Fixed (not derived from the thread count) so
/// the summation order, hence the result, is deterministic.
const WBLOCK: usize = 16;

/// Circular 1D convolution: `y[n,o,j] = b[o] + sum_{c,i} w[o,c,i] * x[n,c,(j*s - K/2 + i) mod L]`.
///
/// `x` is `[N, C_in, L]`, `w` is `[C_out, C_in, K]` with odd `K`, `b` is `[C_out]`; the
/// result is `[N, C_out, ceil(L / stride)]`. f32 only. Forward and backward (gradients for
/// `x`, `w` and `b`) run as faer matmuls on both cores.
pub fn conv1d_circular(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    stride: usize,
) -> Result<Tensor> {
    conv_impl(x, w, b, stride)
}

/// Nearest-neighbour upsampling by `up` along the last axis followed by a stride-1 circular
/// convolution (the upsampled tensor is never built):
/// `y[n,o,j] = b[o] + sum_{c,i} w[o,c,i] * x[n,c,((j - K/2 + i) mod (L*up)) / up]`.
///
/// `x` is `[N, C_in, L]`; the result is `[N, C_out, L * up]`.
///
/// Computed in polyphase form. Output `m*up + f` reads input `m + floor((f + i - K/2) / up)`
/// (mod L) through tap `i`, so each phase `f` is a stride-1 circular convolution of `x`
/// itself, with a kernel of `Kp` taps that sums the taps landing on the same input sample
/// (`phase_map`). The `up` phases run as one convolution with `C_out * up` output
/// channels, interleaved afterwards. For `K = 5, up = 2` that is `Kp = 3`: 40 % fewer
/// multiplications and 70 % less im2col gathering than convolving the upsampled signal.
pub fn upsample_conv1d_circular(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    up: usize,
) -> Result<Tensor> {
    let (n, _, l) = x.dims3()?;
    let (o, c, k) = w.dims3()?;
    check_kernel(k, l, 1, up)?;
    if up == 1 {
        return conv_impl(x, w, b, 1);
    }
    let (map, kp) = phase_map(k, up, w.device())?;
    // [O*C, K] x [K, up*Kp] -> [O, C, up, Kp] -> [O, up, C, Kp]: output channel o*up + f.
    let wp = w
        .reshape((o * c, k))?
        .matmul(&map)?
        .reshape((o, c, up, kp))?
        .transpose(1, 2)?
        .contiguous()?
        .reshape((o * up, c, kp))?;
    check_bias(b, o)?;
    let bp = match b {
        Some(b) => Some(
            b.reshape((o, 1))?
                .broadcast_as((o, up))?
                .contiguous()?
                .reshape(o * up)?,
        ),
        None => None,
    };
    conv_impl(x, &wp, bp.as_ref(), 1)?
        .reshape((n, o, up, l))?
        .transpose(2, 3)?
        .contiguous()?
        .reshape((n, o, l * up))
}

/// The polyphase kernel map of [`upsample_conv1d_circular`]: a `[K, up * Kp]` 0/1 matrix
/// `M` with `M[i, f*Kp + Kp/2 + d] = 1` where `d = floor((f + i - K/2) / up)`, so that
/// `w [O*C, K] * M` holds every phase's kernel; and `Kp`, the smallest odd size covering
/// every offset `d`.
fn phase_map(k: usize, up: usize, dev: &candle_core::Device) -> Result<(Tensor, usize)> {
    let p = (k / 2) as isize;
    let offset = |f: usize, i: usize| (f as isize + i as isize - p).div_euclid(up as isize);
    let half = (0..up)
        .flat_map(|f| (0..k).map(move |i| offset(f, i).unsigned_abs()))
        .max()
        .unwrap_or(0);
    let kp = 2 * half + 1;
    let mut m = vec![0f32; k * up * kp];
    for i in 0..k {
        for f in 0..up {
            let col = f * kp + (half as isize + offset(f, i)) as usize;
            m[i * up * kp + col] = 1.0;
        }
    }
    Ok((Tensor::from_vec(m, (k, up * kp), dev)?, kp))
}

/// Reference for [`conv1d_circular`] from plain candle ops: [`crate::nn::conv1d_circular`]
/// (circular padding by `narrow` + `cat`, then `Tensor::conv1d`), after the same argument
/// checks as the fast op.
pub fn conv1d_circular_plain(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    stride: usize,
) -> Result<Tensor> {
    let (_, _, l) = x.dims3()?;
    let (_, _, k) = w.dims3()?;
    check_kernel(k, l, stride, 1)?;
    crate::nn::conv1d_circular(x, w, b, stride)
}

/// Reference for [`upsample_conv1d_circular`]: [`crate::nn::upsample_conv1d_circular`]
/// (`upsample_nearest1d`, then the plain circular convolution with stride 1).
pub fn upsample_conv1d_circular_plain(
    x: &Tensor,
    w: &Tensor,
    b: Option<&Tensor>,
    up: usize,
) -> Result<Tensor> {
    let (_, _, l) = x.dims3()?;
    let (_, _, k) = w.dims3()?;
    check_kernel(k, l, 1, up)?;
    crate::nn::upsample_conv1d_circular(x, w, b, up)
}

fn check_kernel(k: usize, l: usize, stride: usize, up: usize) -> Result<()> {
    if k % 2 != 1 {
        candle_core::bail!("circular conv1d needs an odd kernel size, got {k}");
    }
    if stride == 0 || up == 0 {
        candle_core::bail!("stride and upsample factor must be >= 1 (got {stride}, {up})");
    }
    if l == 0 || k / 2 > l * up {
        candle_core::bail!("kernel size {k} too large for length {}", l * up);
    }
    Ok(())
}

fn check_bias(b: Option<&Tensor>, o: usize) -> Result<()> {
    match b {
        Some(b) if b.dims() != [o] => {
            candle_core::bail!("conv1d: bias shape {:?}, expected [{o}]", b.dims())
        }
        _ => Ok(()),
    }
}

fn conv_impl(x: &Tensor, w: &Tensor, b: Option<&Tensor>, stride: usize) -> Result<Tensor> {
    let (n, c, l) = x.dims3()?;
    let (o, cw, k) = w.dims3()?;
    if cw != c {
        candle_core::bail!("conv1d: input has {c} channels, kernel expects {cw}");
    }
    for t in [Some(x), Some(w), b].into_iter().flatten() {
        if t.dtype() != DType::F32 || !t.device().is_cpu() {
            candle_core::bail!("fast conv1d supports f32 CPU tensors only");
        }
    }
    check_kernel(k, l, stride, 1)?;
    let g = Geom {
        n,
        c,
        l,
        o,
        k,
        stride,
        lo: l.div_ceil(stride),
    };
    let x = x.contiguous()?;
    let w = w.contiguous()?;
    check_bias(b, o)?;
    match b {
        Some(b) => {
            let b = b.contiguous()?;
            x.apply_op3(&w, &b, ConvOp { g })
        }
        None => x.apply_op2(&w, ConvOp { g }),
    }
}

/// Outputs `j0..j0+len` of one kernel tap read input positions `q0, q0 + stride, ...`.
#[derive(Clone, Copy, Debug)]
struct Run {
    j0: usize,
    q0: usize,
    len: usize,
}

/// Problem geometry shared by the forward and backward kernels.
#[derive(Clone, Copy, Debug)]
struct Geom {
    n: usize,
    c: usize,
    l: usize,
    o: usize,
    k: usize,
    stride: usize,
    /// Output length.
    lo: usize,
}

impl Geom {
    fn ck(&self) -> usize {
        self.c * self.k
    }

    /// For each kernel tap, the input positions its outputs read, as arithmetic runs split
    /// only by the wrap-around: gathering and scattering whole runs as slices is much faster
    /// than going one index at a time.
    fn taps(&self) -> Vec<Vec<Run>> {
        let (l, p) = (self.l as isize, (self.k / 2) as isize);
        (0..self.k)
            .map(|i| {
                let mut r: Vec<Run> = vec![];
                for j in 0..self.lo {
                    let q = ((j * self.stride + i) as isize - p).rem_euclid(l) as usize;
                    match r.last_mut() {
                        Some(last) if last.q0 + last.len * self.stride == q => last.len += 1,
                        _ => r.push(Run {
                            j0: j,
                            q0: q,
                            len: 1,
                        }),
                    }
                }
                r
            })
            .collect()
    }

    fn check(&self, x: usize, w: usize, y: usize) -> Result<()> {
        let (nx, nw, ny) = (
            self.n * self.c * self.l,
            self.o * self.ck(),
            self.n * self.o * self.lo,
        );
        if x != nx || w != nw || y != ny {
            candle_core::bail!("conv1d: buffer sizes {x}/{w}/{y}, expected {nx}/{nw}/{ny}");
        }
        Ok(())
    }
}

/// Row-major `[nrows, ncols]` view with row stride `rs`. Built as a transposed column-major
/// view because faer 0.24.4's `MatMut::from_row_major_slice_with_stride_mut` swaps the two
/// strides (it yields a column-major view that writes out of bounds).
fn row_major_mut(s: &mut [f32], nrows: usize, ncols: usize, rs: usize) -> MatMut<'_, f32> {
    MatMut::from_column_major_slice_with_stride_mut(s, ncols, nrows, rs).transpose_mut()
}

/// Gathers sample `xn` (`[C, L]`) into columns `col0..col0+lo` of `cols` (row stride `rs`).
fn im2col(g: &Geom, taps: &[Vec<Run>], xn: &[f32], cols: &mut [f32], rs: usize, col0: usize) {
    for (ci, xc) in xn.chunks_exact(g.l).enumerate() {
        for (i, runs) in taps.iter().enumerate() {
            let row = &mut cols[(ci * g.k + i) * rs + col0..][..g.lo];
            for r in runs {
                let dst = &mut row[r.j0..r.j0 + r.len];
                if g.stride == 1 {
                    dst.copy_from_slice(&xc[r.q0..r.q0 + r.len]);
                } else {
                    for (d, &v) in dst.iter_mut().zip(xc[r.q0..].iter().step_by(g.stride)) {
                        *d = v;
                    }
                }
            }
        }
    }
}

/// Scatter-adds columns `col0..col0+lo` of `dcols` back into `dxn` (`[C, L]`).
fn col2im(g: &Geom, taps: &[Vec<Run>], dcols: &[f32], rs: usize, col0: usize, dxn: &mut [f32]) {
    for (ci, dxc) in dxn.chunks_exact_mut(g.l).enumerate() {
        for (i, runs) in taps.iter().enumerate() {
            let row = &dcols[(ci * g.k + i) * rs + col0..][..g.lo];
            for r in runs {
                let src = &row[r.j0..r.j0 + r.len];
                if g.stride == 1 {
                    for (d, &v) in dxc[r.q0..r.q0 + r.len].iter_mut().zip(src) {
                        *d += v;
                    }
                } else {
                    for (d, &v) in dxc[r.q0..].iter_mut().step_by(g.stride).zip(src) {
                        *d += v;
                    }
                }
            }
        }
    }
}

fn forward(g: &Geom, x: &[f32], w: &[f32], b: Option<&[f32]>) -> Result<Vec<f32>> {
    g.check(x.len(), w.len(), g.n * g.o * g.lo)?;
    let (ck, lo, o) = (g.ck(), g.lo, g.o);
    let taps = g.taps();
    let wm = MatRef::from_row_major_slice(w, o, ck);
    let mut y = vec![0f32; g.n * o * lo];
    let rs = BLOCK * lo;
    y.par_chunks_mut(BLOCK * o * lo)
        .zip(x.par_chunks(BLOCK * g.c * g.l))
        .for_each(|(yb, xb)| {
            let nb = yb.len() / (o * lo);
            let mut cols = vec![0f32; ck * rs];
            let mut out = vec![0f32; o * rs];
            for (s, xn) in xb.chunks_exact(g.c * g.l).enumerate() {
                im2col(g, &taps, xn, &mut cols, rs, s * lo);
            }
            let cm = MatRef::from_row_major_slice_with_stride(&cols, ck, nb * lo, rs);
            let om = row_major_mut(&mut out, o, nb * lo, rs);
            matmul(om, Accum::Replace, wm, cm, 1.0, Par::Seq);
            for (s, yn) in yb.chunks_exact_mut(o * lo).enumerate() {
                for (oi, yr) in yn.chunks_exact_mut(lo).enumerate() {
                    let src = &out[oi * rs + s * lo..][..lo];
                    let bias = b.map_or(0.0, |b| b[oi]);
                    for (d, &v) in yr.iter_mut().zip(src) {
                        *d = v + bias;
                    }
                }
            }
        });
    Ok(y)
}

/// Copies the `[O, Lo]` gradients of a block of samples into `[O, nb*Lo]` (row stride `rs`).
fn gather_dy(g: &Geom, dyb: &[f32], buf: &mut [f32], rs: usize) {
    for (s, dyn_) in dyb.chunks_exact(g.o * g.lo).enumerate() {
        for (oi, r) in dyn_.chunks_exact(g.lo).enumerate() {
            buf[oi * rs + s * g.lo..][..g.lo].copy_from_slice(r);
        }
    }
}

fn input_grad(g: &Geom, dy: &[f32], w: &[f32]) -> Result<Vec<f32>> {
    g.check(g.n * g.c * g.l, w.len(), dy.len())?;
    let (ck, lo, o) = (g.ck(), g.lo, g.o);
    let taps = g.taps();
    let wt = MatRef::from_row_major_slice(w, o, ck).transpose();
    let mut dx = vec![0f32; g.n * g.c * g.l];
    let rs = BLOCK * lo;
    dx.par_chunks_mut(BLOCK * g.c * g.l)
        .zip(dy.par_chunks(BLOCK * o * lo))
        .for_each(|(dxb, dyb)| {
            let nb = dyb.len() / (o * lo);
            let mut dyc = vec![0f32; o * rs];
            let mut dcols = vec![0f32; ck * rs];
            gather_dy(g, dyb, &mut dyc, rs);
            let dm = MatRef::from_row_major_slice_with_stride(&dyc, o, nb * lo, rs);
            let cm = row_major_mut(&mut dcols, ck, nb * lo, rs);
            matmul(cm, Accum::Replace, wt, dm, 1.0, Par::Seq);
            for (s, dxn) in dxb.chunks_exact_mut(g.c * g.l).enumerate() {
                col2im(g, &taps, &dcols, rs, s * lo, dxn);
            }
        });
    Ok(dx)
}

/// Returns `[O, C*K]`, followed (if `bias`) by the bias gradient `[O]` as an extra column,
/// i.e. a row-major `[O, C*K + 1]` matrix.
fn weight_grad(g: &Geom, x: &[f32], dy: &[f32], bias: bool) -> Result<Vec<f32>> {
    g.check(x.len(), g.o * g.ck(), dy.len())?;
    let (ck, lo, o) = (g.ck(), g.lo, g.o);
    let ckb = ck + usize::from(bias);
    let taps = g.taps();
    let rs = WBLOCK * lo;
    let partials: Vec<Vec<f32>> = x
        .par_chunks(WBLOCK * g.c * g.l)
        .zip(dy.par_chunks(WBLOCK * o * lo))
        .map(|(xb, dyb)| {
            let nb = dyb.len() / (o * lo);
            let mut cols = vec![0f32; ckb * rs];
            if bias {
                cols[ck * rs..].fill(1.0);
            }
            let mut dyc = vec![0f32; o * rs];
            for (s, xn) in xb.chunks_exact(g.c * g.l).enumerate() {
                im2col(g, &taps, xn, &mut cols, rs, s * lo);
            }
            gather_dy(g, dyb, &mut dyc, rs);
            let mut acc = vec![0f32; o * ckb];
            let dm = MatRef::from_row_major_slice_with_stride(&dyc, o, nb * lo, rs);
            let cm = MatRef::from_row_major_slice_with_stride(&cols, ckb, nb * lo, rs);
            let am = MatMut::from_row_major_slice_mut(&mut acc, o, ckb);
            matmul(am, Accum::Replace, dm, cm.transpose(), 1.0, Par::Seq);
            acc
        })
        .collect();
    let mut dw = vec![0f32; o * ckb];
    for p in &partials {
        for (d, v) in dw.iter_mut().zip(p) {
            *d += v;
        }
    }
    Ok(dw)
}

/// The convolution itself; a `CustomOp2` without bias, a `CustomOp3` with bias.
struct ConvOp {
    g: Geom,
}

/// `dy -> dx` (arguments: `dy`, `w`).
struct InputGradOp {
    g: Geom,
}

/// `(x, dy) -> [dW | db]` (arguments: `x`, `dy`).
struct WeightGradOp {
    g: Geom,
    bias: bool,
}

impl ConvOp {
    fn out_shape(&self) -> Shape {
        Shape::from((self.g.n, self.g.o, self.g.lo))
    }

    /// Gradients of x (only if x is part of the graph), w, and (if `bias`) b.
    fn grads(
        &self,
        x: &Tensor,
        w: &Tensor,
        dy: &Tensor,
        bias: bool,
    ) -> Result<(Option<Tensor>, Tensor, Option<Tensor>)> {
        let g = self.g;
        let dy = dy.contiguous()?;
        let dx = if x.track_op() {
            Some(dy.apply_op2_no_bwd(w, &InputGradOp { g })?)
        } else {
            None
        };
        let dwb = x.apply_op2_no_bwd(&dy, &WeightGradOp { g, bias })?;
        let ck = g.ck();
        if bias {
            let dw = dwb.narrow(1, 0, ck)?.reshape((g.o, g.c, g.k))?;
            let db = dwb.narrow(1, ck, 1)?.reshape(g.o)?;
            Ok((dx, dw, Some(db)))
        } else {
            Ok((dx, dwb.reshape((g.o, g.c, g.k))?, None))
        }
    }
}

impl CustomOp2 for ConvOp {
    fn name(&self) -> &'static str {
        "conv1d-circular"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let y = forward(&self.g, slice(s1, l1)?, slice(s2, l2)?, None)?;
        Ok((CpuStorage::F32(y), self.out_shape()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, _) = self.grads(x, w, dy, false)?;
        Ok((dx, Some(dw)))
    }
}

impl CustomOp3 for ConvOp {
    fn name(&self) -> &'static str {
        "conv1d-circular-bias"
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
        let b = slice(s3, l3)?;
        if b.len() != self.g.o {
            candle_core::bail!("conv1d: bias has {} values, expected {}", b.len(), self.g.o);
        }
        let y = forward(&self.g, slice(s1, l1)?, slice(s2, l2)?, Some(b))?;
        Ok((CpuStorage::F32(y), self.out_shape()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, db) = self.grads(x, w, dy, true)?;
        Ok((dx, Some(dw), db))
    }
}

impl CustomOp2 for InputGradOp {
    fn name(&self) -> &'static str {
        "conv1d-circular-input-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let g = self.g;
        let dx = input_grad(&g, slice(s1, l1)?, slice(s2, l2)?)?;
        Ok((CpuStorage::F32(dx), Shape::from((g.n, g.c, g.l))))
    }
}

impl CustomOp2 for WeightGradOp {
    fn name(&self) -> &'static str {
        "conv1d-circular-weight-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let g = self.g;
        let dw = weight_grad(&g, slice(s1, l1)?, slice(s2, l2)?, self.bias)?;
        let cols = g.ck() + usize::from(self.bias);
        Ok((CpuStorage::F32(dw), Shape::from((g.o, cols))))
    }
}

#[cfg(test)]
mod tests;
