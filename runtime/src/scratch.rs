//! The step's scratch for quantised activations, which also carries the policy's kernel
//! choice to every layer, and the element-wise operations dispatched on that choice
//! (activation quantisation, ELU).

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
    /// ELU in place (`activation::elu` on every value): on x86-64 AVX2 hosts the same
    /// operations in intrinsics, 8 lanes at a time (no FMA, so the same bits:
    /// `avx2::tests::elu_equals_scalar`). The compiler's own vectorisation of the scalar loop
    /// stores through `VMASKMOVPS` (to keep `x` where `max`'s NaN rule would pick it),
    /// which is slow on AMD cores.
    pub fn elu(&self, xs: &mut [f32]) {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        if let crate::kernels::Kernels::Avx2 | crate::kernels::Kernels::Avx512Vnni = self.k.get() {
            // SAFETY: these kernels are only chosen when the CPU has AVX2 (`Choice` holds
            // supported kernels only).
            return unsafe { crate::avx2::elu_inplace(xs) };
        }
        crate::activation::elu_slice(xs);
    }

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

/// `quant::quantize` through the SIMD copy of `k` where there is one (AVX2 on x86-64 hosts,
/// bit-identical: test `avx2::tests::quantize_equals_reference`), else `quant::quantize`.
#[inline]
pub(crate) fn quantize_with(x: &[f32], q: &mut [i8], k: Choice) -> f32 {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    if let crate::kernels::Kernels::Avx2 | crate::kernels::Kernels::Avx512Vnni = k.get() {
        // SAFETY: these kernels are only chosen when the CPU has AVX2 (`Choice` holds
        // supported kernels only).
        return unsafe { crate::avx2::quantize(x, q) };
    }
    let _ = k;
    crate::quant::quantize(x, q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Kernels;

    #[test]
    fn elu_equals_scalar_elu_bit_for_bit() {
        // The host's vectorised copy must give what the MCU's scalar loop gives.
        let mut s = 7u32;
        let xs: Vec<f32> = (0..4099)
            .map(|i| match i % 97 {
                0 => f32::NAN,
                1 => f32::NEG_INFINITY,
                2 => -0.0,
                _ => {
                    s = crate::lcg::step(s);
                    (s >> 8) as f32 / (1u32 << 24) as f32 * 40.0 - 30.0
                }
            })
            .collect();
        let mut ys = xs.clone();
        let (mut q, mut p) = ([0i8; 0], [0u32; 0]);
        QScratch::new(Choice::new(Kernels::detect()), &mut q, &mut p).elu(&mut ys);
        for (x, y) in xs.iter().zip(&ys) {
            assert_eq!(y.to_bits(), crate::activation::elu(*x).to_bits(), "at {x}");
        }
    }
}
