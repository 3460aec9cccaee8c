//! Symmetric int8 quantisation of activations, done once per layer input.
//!
//! One scale for the whole input vector (`max |x| / 127`) keeps the inner loops pure integer;
//! the hidden state itself always stays f32.

/// Quantises `x` into `q` (same length) and returns the scale `s` with `x ~= q * s`.
///
/// Work does not depend on the values: one max pass and one rounding pass. An all-zero or
/// non-finite maximum yields scale 0 and all-zero `q` (the layer then outputs its bias).
pub fn quantize(x: &[f32], q: &mut [i8]) -> f32 {
    let amax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let (scale, inv) = if amax > 0.0 && amax.is_finite() {
        (amax / 127.0, 127.0 / amax)
    } else {
        (0.0, 0.0)
    };
    for (qi, &xi) in q.iter_mut().zip(x) {
        let v = xi * inv;
        // Round half away from zero; `as` saturates and maps NaN to 0. Through i32 and an
        // integer clamp this is exactly `as i8`, in fewer instructions on the Cortex-M
        // (`VCVT` saturates to i32 and maps NaN to 0 by itself, the clamp is one `SSAT`).
        *qi = ((v + 0.5f32.copysign(v)) as i32).clamp(-128, 127) as i8;
    }
    scale
}

use crate::kernels::Choice;

/// How a layer's integer kernel wants its quantised input packed (see `crate::dsp`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Packing {
    /// No packing (f32 layers).
    None,
    /// int8 weights: per 4 inputs `(x0, x2) (x1, x3)` ([`crate::dsp::pack_pairs`]).
    Pairs,
    /// int4 weights: per 8 inputs `(x0, x4) (x1, x5) (x2, x6) (x3, x7)`, the last 8
    /// zero-padded ([`crate::dsp::pack_i4`]).
    Quads,
}

/// Scratch for quantised activations: int8 values and, on ARM, their SMLAD packing; also
/// carries the policy's kernel choice to every layer.
pub struct QScratch<'s> {
    /// The kernels every layer runs (supported on this CPU: the SIMD kernels rely on it).
    pub k: Choice,
    /// One int8 per input value.
    pub q: &'s mut [i8],
    /// Two 16-bit values per word (see `dsp::pack_pairs`); half as many words as `q` values.
    pub p: &'s mut [u32],
}

impl QScratch<'_> {
    /// Quantises `x`; returns `(q, packed, scale)` views of the first `x.len()` values.
    /// The packing is only done where the DSP kernels use it (ARM); elsewhere it is empty.
    pub fn load(&mut self, x: &[f32], packing: Packing) -> (&[i8], &[u32], f32) {
        let n = x.len().min(self.q.len());
        let (q, _) = self.q.split_at_mut(n);
        let sx = quantize(x, q);
        // Unit tests pack on the host too so the DSP path is checked against the portable one.
        let words = match packing {
            _ if !cfg!(any(target_arch = "arm", test)) => 0,
            Packing::None => 0,
            Packing::Pairs => n / 4 * 2,
            Packing::Quads => n.div_ceil(8) * 4,
        }
        .min(self.p.len());
        let (p, _) = self.p.split_at_mut(words);
        match packing {
            Packing::Pairs => crate::dsp::pack_pairs(q, p),
            Packing::Quads => crate::dsp::pack_i4(q, p),
            Packing::None => {}
        }
        (q, p, sx)
    }

    /// Quantises `x` without packing; returns the int8 values, the whole packing buffer
    /// (for a caller that packs pieces of `q` itself, e.g. conv windows that do not start
    /// on whole groups of 8) and the scale.
    pub fn load_unpacked(&mut self, x: &[f32]) -> (&[i8], &mut [u32], f32) {
        let n = x.len().min(self.q.len());
        let (q, _) = self.q.split_at_mut(n);
        let sx = quantize(x, q);
        (q, &mut *self.p, sx)
    }
}
