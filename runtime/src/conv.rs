//! Strided 1D convolution with circular padding, channels-last.
//!
//! The input lives in a buffer padded by `k / 2` positions on each side, the pads being
//! copies of the other end of the scan (it wraps at 360 degrees). With channels-last storage
//! output position `j` then reads one contiguous window of `k * c_in` values starting at
//! `j * stride * c_in`, so the convolution is one matrix-vector product per output position
//! with the weight matrix `[c_out, k * c_in]`.

#[cfg(all(feature = "std", target_arch = "x86_64"))]
use crate::kernels::Kernels;
use crate::linear::{Linear, Weights};
use crate::scratch::{Packing, QScratch};

/// One encoder convolution.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Conv<'a> {
    /// Weights `[c_out, k * c_in]` (column `i * c_in + c`), bias `[c_out]`.
    pub lin: Linear<'a>,
    pub kernel: usize,
    pub stride: usize,
    pub c_in: usize,
    pub len_in: usize,
    pub len_out: usize,
}

impl Conv<'_> {
    /// Padding on each side.
    pub const fn pad(kernel: usize) -> usize {
        kernel / 2
    }

    /// Whether every window starts on and spans whole groups of 8 inputs, so the int4
    /// packing of the whole padded input serves each window.
    fn int4_windows_aligned(&self) -> bool {
        (self.stride * self.c_in).is_multiple_of(8) && (self.kernel * self.c_in).is_multiple_of(8)
    }

    /// `padded`: `(len_in + 2 * pad) * c_in` values with the pads already filled;
    /// `out`: `len_out * c_out` values, channels-last. No activation.
    pub fn forward(&self, padded: &[f32], out: &mut [f32], qs: &mut QScratch<'_>) -> usize {
        let mut done = 0;
        let win = self.kernel * self.c_in;
        let step = self.stride * self.c_in;
        let c_out = self.lin.rows;
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let (Weights::F32(w), Kernels::Avx2 | Kernels::Avx512Vnni) = (self.lin.w, qs.k.get()) {
            // SAFETY: these kernels are only chosen when the CPU has AVX2 and FMA (`Choice`
            // holds supported kernels only). Bit-identical to `forward_f32` per position.
            if w.len() == c_out * win
                && self.lin.b.len() == c_out
                && unsafe {
                    crate::avx2::conv_f32(w, self.lin.b, win, padded, step, self.len_out, out)
                }
            {
                return self.len_out * c_out * win;
            }
        }
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let (Weights::Int8 { q, scales }, Kernels::Avx2 | Kernels::Avx512Vnni) =
            (self.lin.w, qs.k.get())
        {
            if let Some(done) = self.forward_i8_narrow_avx2(q, scales, padded, out, qs) {
                return done;
            }
        }
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let (Weights::Int4 { q, scales, group }, Kernels::Avx2) = (self.lin.w, qs.k.get()) {
            if let Some(done) = self.forward_i4_avx2(q, scales, group, padded, out, qs) {
                return done;
            }
        }
        let outs = out.chunks_exact_mut(c_out.max(1)).take(self.len_out);
        match self.lin.w {
            Weights::F32(w) => {
                for (j, y) in outs.enumerate() {
                    if let Some(x) = padded.get(j * step..j * step + win) {
                        done += self.lin.forward_f32(w, x, y, qs.k);
                    }
                }
            }
            Weights::Int4 { .. } if !self.int4_windows_aligned() => {
                // Windows that do not start on (or do not span) whole groups of 8 inputs,
                // i.e. `conv0`'s 5: each window is packed on its own, zero-padded to its
                // last 8, so the SMLAD kernel still runs it.
                let k = qs.k;
                let (q, p, sx) = qs.load_unpacked(padded);
                let p = p.get_mut(..win.div_ceil(8) * 4).unwrap_or(&mut []);
                for (j, y) in outs.enumerate() {
                    if let Some(x) = q.get(j * step..j * step + win) {
                        crate::dsp::pack_i4(x, p);
                        done += self.lin.forward_q(x, p, sx, y, k);
                    }
                }
            }
            _ => {
                let packing = self.lin.packing();
                let k = qs.k;
                let (q, p, sx) = qs.load(padded, packing);
                // The packed view needs windows starting on a whole packing group.
                let unit = if packing == Packing::Quads { 8 } else { 4 };
                let packed = step.is_multiple_of(unit) && !p.is_empty();
                let pw = win / unit * unit / 2;
                for (j, y) in outs.enumerate() {
                    let xp = if packed {
                        p.get(j * step / 2..j * step / 2 + pw).unwrap_or(&[])
                    } else {
                        &[]
                    };
                    if let Some(x) = q.get(j * step..j * step + win) {
                        done += self.lin.forward_q(x, xp, sx, y, k);
                    }
                }
            }
        }
        done
    }
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
impl Conv<'_> {
    /// int4 weights on AVX2: the input quantised once, then every position through the
    /// layer's tiled copy (`tiled_i4`, made when the policy was), else `avx2::conv_i4`
    /// (the scales transposed once for the layer, not per position), and the same
    /// `y * sx + b` as `Linear::forward_q`; `None` (nothing done) where those kernels do
    /// not take the layer.
    fn forward_i4_avx2(
        &self,
        q: &[u8],
        scales: crate::scales::Scales<'_>,
        group: usize,
        padded: &[f32],
        out: &mut [f32],
        qs: &mut QScratch<'_>,
    ) -> Option<usize> {
        let win = self.kernel * self.c_in;
        let step = self.stride * self.c_in;
        let c_out = self.lin.rows;
        if self.lin.cols != win || self.lin.b.len() != c_out || c_out == 0 {
            return None;
        }
        let n = self.len_out.checked_mul(c_out)?;
        let y = out.get_mut(..n)?;
        let (xq, sx, tiles) = qs.load_tiled(padded);
        let len_out = self.len_out;
        // SAFETY: `Kernels::Avx2` is only chosen when the CPU has AVX2 and FMA (`Choice`
        // holds supported kernels only).
        let ran = unsafe {
            tiles.find(q).is_some_and(|t| t.conv(xq, step, len_out, y))
                || (win <= crate::avx2::NARROW_WIN
                    && crate::avx2::conv_i4_narrow(q, scales, group, xq, win, step, len_out, y))
                || crate::avx2::conv_i4(q, scales, group, xq, win, step, len_out, y)
        };
        if !ran {
            return None;
        }
        for yj in y.chunks_exact_mut(c_out) {
            for (yo, &b) in yj.iter_mut().zip(self.lin.b) {
                *yo = *yo * sx + b;
            }
        }
        Some(n * win)
    }

    /// int8 weights with narrow windows (`conv0`'s 5 columns) on AVX2: the input quantised
    /// once, every position through `avx2::conv_i8_narrow`, then the same
    /// `dot * (s * sx) + b` as `Linear::forward_q`; `None` (nothing done) where that kernel
    /// does not take the layer.
    fn forward_i8_narrow_avx2(
        &self,
        q: &[i8],
        scales: &[f32],
        padded: &[f32],
        out: &mut [f32],
        qs: &mut QScratch<'_>,
    ) -> Option<usize> {
        let win = self.kernel * self.c_in;
        let step = self.stride * self.c_in;
        let c_out = self.lin.rows;
        if win > crate::avx2::NARROW_WIN
            || self.lin.cols != win
            || self.lin.b.len() != c_out
            || scales.len() != c_out
            || c_out == 0
        {
            return None;
        }
        let n = self.len_out.checked_mul(c_out)?;
        let y = out.get_mut(..n)?;
        let (xq, _, sx) = qs.load_unpacked(padded);
        // SAFETY: `Kernels::Avx2` and `Kernels::Avx512Vnni` are only chosen when the CPU
        // has AVX2 (`Choice` holds supported kernels only).
        if !unsafe { crate::avx2::conv_i8_narrow(q, xq, win, step, self.len_out, y) } {
            return None;
        }
        for yj in y.chunks_exact_mut(c_out) {
            for ((yo, &s), &b) in yj.iter_mut().zip(scales).zip(self.lin.b) {
                *yo = *yo * (s * sx) + b;
            }
        }
        Some(n * win)
    }
}

/// Fills the circular pads of a channels-last buffer holding `len` positions of `c`
/// channels in its middle (`pad` positions of room on each side).
pub(crate) fn wrap_pad(buf: &mut [f32], len: usize, c: usize, pad: usize) {
    if len == 0 {
        return;
    }
    for j in (0..pad).chain(pad + len..len + 2 * pad) {
        // Padded position j holds scan position (j - pad) mod len.
        let src = (j + len * (pad / len + 1) - pad) % len + pad;
        let (s, d) = (src * c, j * c);
        if s + c <= buf.len() && d + c <= buf.len() {
            buf.copy_within(s..s + c, d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scratch::QScratch;

    /// The DSP-packed int8 and int4 paths give exactly the portable paths' outputs (int4:
    /// windows packed once and windows packed one by one, groups of 32 and 64).
    #[test]
    fn packed_conv_equals_portable() {
        let mut next = crate::lcg::lcg(3u32);
        let mut r = || {
            let s = next();
            (s >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        let shapes = [(32usize, 5usize, 2usize), (64, 3, 1), (1, 5, 2), (6, 3, 1)];
        // Rows in whole tiles of eight, and with some left over (the AVX2 conv kernels).
        for ((c_in, k, stride), c_out) in shapes.into_iter().flat_map(|s| [(s, 8), (s, 20)]) {
            let len_in = 40usize;
            let len_out = len_in.div_ceil(stride);
            let cols = k * c_in;
            let q: Vec<i8> = (0..c_out * cols).map(|_| (r() * 127.0) as i8).collect();
            let scales: Vec<f32> = (0..c_out).map(|_| r().abs() * 0.01).collect();
            let b: Vec<f32> = (0..c_out).map(|_| r()).collect();
            // int4 weights (groups of 32 and 64, as many bytes as the larger needs) whose
            // windows are packed once (c_in 32, 64) or one by one (c_in 1, 6).
            let q4: Vec<u8> = (0..c_out * cols.div_ceil(64) * 32)
                .map(|_| (r() * 1000.0) as i32 as u8)
                .collect();
            let s4: Vec<f32> = (0..c_out * cols.div_ceil(32))
                .map(|_| r().abs() * 0.01)
                .collect();
            let h4: Vec<u16> = s4.iter().map(|&v| crate::half::f32_to_f16(v)).collect();
            let kinds = [
                Weights::Int8 {
                    q: &q,
                    scales: &scales,
                },
                Weights::Int4 {
                    q: &q4[..c_out * cols.div_ceil(32) * 16],
                    scales: crate::scales::Scales::F32(&s4),
                    group: 32,
                },
                Weights::Int4 {
                    q: &q4,
                    scales: crate::scales::Scales::F16(&h4[..c_out * cols.div_ceil(64)]),
                    group: 64,
                },
            ];
            for w in kinds {
                let conv = Conv {
                    lin: Linear {
                        rows: c_out,
                        cols,
                        w,
                        b: &b,
                    },
                    kernel: k,
                    stride,
                    c_in,
                    len_in,
                    len_out,
                };
                let n = (len_in + 2 * (k / 2)) * c_in;
                let x: Vec<f32> = (0..n).map(|_| r()).collect();
                let (mut q1, mut p1) = (vec![0i8; n], vec![0u32; n.div_ceil(8) * 4]);
                let (mut q2, mut p2) = (vec![0i8; n], Vec::<u32>::new());
                let mut y1 = vec![0.0; len_out * c_out];
                let mut y2 = vec![0.0; len_out * c_out];
                let m1 = conv.forward(
                    &x,
                    &mut y1,
                    &mut QScratch::new(
                        crate::kernels::Choice::new(crate::kernels::Kernels::Portable),
                        &mut q1,
                        &mut p1,
                    ),
                );
                let m2 = conv.forward(
                    &x,
                    &mut y2,
                    &mut QScratch::new(
                        crate::kernels::Choice::new(crate::kernels::Kernels::detect()),
                        &mut q2,
                        &mut p2,
                    ),
                );
                assert_eq!(y1, y2, "c_in {c_in} k {k} s {stride} {w:?}");
                assert_eq!(m1, m2);
                // The int4 layers' tiled copy (what a policy on `Kernels::Avx2` runs).
                #[cfg(all(feature = "std", target_arch = "x86_64"))]
                if crate::kernels::Kernels::Avx2.supported() {
                    let mut qs = QScratch::new(
                        crate::kernels::Choice::new(crate::kernels::Kernels::Avx2),
                        &mut q2,
                        &mut p2,
                    );
                    qs.tiles = crate::tiled_i4::Tiles::new(conv.lin.tiled().into_iter());
                    let mut y5 = vec![0.0; len_out * c_out];
                    assert_eq!(conv.forward(&x, &mut y5, &mut qs), m1);
                    assert_eq!(y1, y5, "tiled, c_in {c_in} k {k} s {stride} {w:?}");
                }
                assert_eq!(m1, len_out * c_out * cols);
                // And a plain linear layer with a ragged tail (cols not a multiple of 4).
                let lin = Linear {
                    rows: c_out,
                    cols: cols - 2,
                    w: Weights::Int8 {
                        q: &q[..c_out * (cols - 2)],
                        scales: &scales,
                    },
                    b: &b,
                };
                let (mut y3, mut y4) = (vec![0.0; c_out], vec![0.0; c_out]);
                lin.forward(
                    &x[..cols - 2],
                    &mut y3,
                    &mut QScratch::new(
                        crate::kernels::Choice::new(crate::kernels::Kernels::Portable),
                        &mut q1,
                        &mut p1,
                    ),
                );
                lin.forward(
                    &x[..cols - 2],
                    &mut y4,
                    &mut QScratch::new(
                        crate::kernels::Choice::new(crate::kernels::Kernels::detect()),
                        &mut q2,
                        &mut p2,
                    ),
                );
                assert_eq!(y3, y4);
            }
        }
    }
}
