//! Strided 1D convolution with circular padding, channels-last.
//!
//! The input lives in a buffer padded by `k / 2` positions on each side, the pads being
//! copies of the other end of the scan (it wraps at 360 degrees). With channels-last storage
//! output position `j` then reads one contiguous window of `k * c_in` values starting at
//! `j * stride * c_in`, so the convolution is one matrix-vector product per output position
//! with the weight matrix `[c_out, k * c_in]`.

use crate::linear::{Linear, Weights};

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

    /// `padded`: `(len_in + 2 * pad) * c_in` values with the pads already filled;
    /// `out`: `len_out * c_out` values, channels-last. No activation.
    pub fn forward(&self, padded: &[f32], out: &mut [f32], qbuf: &mut [i8]) -> usize {
        let mut done = 0;
        let win = self.kernel * self.c_in;
        let step = self.stride * self.c_in;
        let c_out = self.lin.rows;
        let outs = out.chunks_exact_mut(c_out.max(1)).take(self.len_out);
        match self.lin.w {
            Weights::F32(w) => {
                for (j, y) in outs.enumerate() {
                    if let Some(x) = padded.get(j * step..j * step + win) {
                        done += self.lin.forward_f32(w, x, y);
                    }
                }
            }
            _ => {
                let n = padded.len().min(qbuf.len());
                let (q, _) = qbuf.split_at_mut(n);
                let sx = crate::quant::quantize(padded, q);
                for (j, y) in outs.enumerate() {
                    if let Some(x) = q.get(j * step..j * step + win) {
                        done += self.lin.forward_q(x, sx, y);
                    }
                }
            }
        }
        done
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
