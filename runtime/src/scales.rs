//! The per-group scales of an int4 weight matrix, as the model file stores them (f32 or
//! f16), read by every int4 kernel.

/// Per-group scales of an int4 matrix, as the file stores them.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Scales<'a> {
    /// f32 values (format version 1).
    F32(&'a [f32]),
    /// IEEE 754 half-precision bit patterns (format version 2).
    F16(&'a [u16]),
}

impl<'a> Scales<'a> {
    /// Bytes the scales take.
    pub fn bytes(&self) -> usize {
        match self {
            Scales::F32(s) => 4 * s.len(),
            Scales::F16(s) => 2 * s.len(),
        }
    }

    /// The `n` scales from `start` (fewer if out of range; shapes are checked at load).
    pub(crate) fn range(&self, start: usize, n: usize) -> Scales<'a> {
        fn sub<T>(s: &[T], start: usize, n: usize) -> &[T] {
            s.get(start..start + n).unwrap_or(&[])
        }
        match *self {
            Scales::F32(s) => Scales::F32(sub(s, start, n)),
            Scales::F16(s) => Scales::F16(sub(s, start, n)),
        }
    }

    /// Scale `i` as f32 (0 when out of range).
    #[inline(always)]
    pub(crate) fn get(&self, i: usize) -> f32 {
        match self {
            Scales::F32(s) => s.get(i).copied().unwrap_or(0.0),
            Scales::F16(s) => s.get(i).map_or(0.0, |&h| crate::half::f16_to_f32(h)),
        }
    }
}
