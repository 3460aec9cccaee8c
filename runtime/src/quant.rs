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
        // Round half away from zero; `as` saturates and maps NaN to 0.
        *qi = (v + 0.5f32.copysign(v)) as i8;
    }
    scale
}

/// Scratch for quantised activations: int8 values and, on ARM, their SMLAD packing.
pub struct QScratch<'s> {
    /// One int8 per input value.
    pub q: &'s mut [i8],
    /// Two 16-bit values per word (see `dsp::pack_pairs`); half as many words as `q` values.
    pub p: &'s mut [u32],
}

impl QScratch<'_> {
    /// Quantises `x`; returns `(q, packed, scale)` views of the first `x.len()` values.
    /// The packing is only done where the DSP kernel uses it (ARM); elsewhere it is empty.
    pub fn load(&mut self, x: &[f32]) -> (&[i8], &[u32], f32) {
        let n = x.len().min(self.q.len());
        let (q, _) = self.q.split_at_mut(n);
        let sx = quantize(x, q);
        // Unit tests pack on the host too so the DSP path is checked against the portable one.
        let words = if cfg!(any(target_arch = "arm", test)) {
            (n / 4 * 2).min(self.p.len())
        } else {
            0
        };
        let (p, _) = self.p.split_at_mut(words);
        crate::dsp::pack_pairs(q, p);
        (q, p, sx)
    }
}
