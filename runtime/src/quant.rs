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
    let (scale, inv) = scale_of(amax);
    for (qi, &xi) in q.iter_mut().zip(x) {
        *qi = round_q(xi * inv);
    }
    scale
}

/// [`quantize`] through the SIMD copy of `k` where there is one (AVX2 on x86-64 hosts,
/// bit-identical: test `avx2::tests::quantize_equals_reference`), else [`quantize`].
#[inline]
pub(crate) fn quantize_with(x: &[f32], q: &mut [i8], k: Choice) -> f32 {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if let crate::kernels::Kernels::Avx2 | crate::kernels::Kernels::Avx512Vnni = k.get() {
        // SAFETY: these kernels are only chosen when the CPU has AVX2 (`Choice` holds
        // supported kernels only).
        return unsafe { crate::avx2::quantize(x, q) };
    }
    let _ = k;
    quantize(x, q)
}

/// `(scale, 1 / scale)` for the largest magnitude `amax`: `(amax / 127, 127 / amax)`, or
/// `(0, 0)` when `amax` is zero or not finite.
#[inline(always)]
pub(crate) fn scale_of(amax: f32) -> (f32, f32) {
    if amax > 0.0 && amax.is_finite() {
        (amax / 127.0, 127.0 / amax)
    } else {
        (0.0, 0.0)
    }
}

/// One scaled value `v = x / scale` to int8.
#[inline(always)]
pub(crate) fn round_q(v: f32) -> i8 {
    // Round half away from zero; `as` saturates and maps NaN to 0. Through i32 and an
    // integer clamp this is exactly `as i8`, in fewer instructions on the Cortex-M
    // (`VCVT` saturates to i32 and maps NaN to 0 by itself, the clamp is one `SSAT`).
    ((v + 0.5f32.copysign(v)) as i32).clamp(-128, 127) as i8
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
    /// The int4 layers copied into tiles for `Kernels::Avx2` (empty for other kernels).
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    pub tiles: crate::tiled_i4::Tiles,
}

impl<'s> QScratch<'s> {
    /// Scratch over `q` and `p` for kernels `k`, without tiled layers.
    pub fn new(k: Choice, q: &'s mut [i8], p: &'s mut [u32]) -> Self {
        QScratch {
            k,
            q,
            p,
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            tiles: crate::tiled_i4::Tiles::default(),
        }
    }
}

impl QScratch<'_> {
    /// Quantises `x`; returns `(q, packed, scale)` views of the first `x.len()` values.
    /// The packing is only done where the DSP kernels use it (ARM); elsewhere it is empty.
    pub fn load(&mut self, x: &[f32], packing: Packing) -> (&[i8], &[u32], f32) {
        let n = x.len().min(self.q.len());
        let (q, _) = self.q.split_at_mut(n);
        let sx = quantize_with(x, q, self.k);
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
        let sx = quantize_with(x, q, self.k);
        (q, &mut *self.p, sx)
    }

    /// Quantises `x` without packing; returns the int8 values, the scale and the tiled
    /// int4 layers.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    pub fn load_tiled(&mut self, x: &[f32]) -> (&[i8], f32, &crate::tiled_i4::Tiles) {
        let n = x.len().min(self.q.len());
        let (q, _) = self.q.split_at_mut(n);
        let sx = quantize_with(x, q, self.k);
        (q, sx, &self.tiles)
    }
}
