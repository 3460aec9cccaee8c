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
        let each = match self {
            Scales::F32(_) => 4,
            Scales::F16(_) => 2,
        };
        each * self.len()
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

    /// Number of scales.
    pub(crate) fn len(&self) -> usize {
        match self {
            Scales::F32(s) => s.len(),
            Scales::F16(s) => s.len(),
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

/// The layout of a packed int4 matrix handed to a SIMD kernel, checked once for all of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct I4Layout {
    /// Scale groups per row.
    pub groups: usize,
    /// Packed bytes per row (whole groups, two weights per byte).
    pub row_bytes: usize,
}

/// The layout of `rows` rows of `cols` int4 weights in groups of `group` (a multiple of
/// 32), or `None` when the `q_len` packed bytes or the `n_scales` scales are too few for
/// it, the group is not a multiple of 32 or there are no columns: the kernels then refuse
/// the call instead of reading out of range.
pub(crate) fn i4_layout(
    q_len: usize,
    n_scales: usize,
    group: usize,
    rows: usize,
    cols: usize,
) -> Option<I4Layout> {
    if group == 0 || !group.is_multiple_of(32) || cols == 0 {
        return None;
    }
    let groups = cols.div_ceil(group);
    let row_bytes = groups.checked_mul(group)? / 2;
    let enough = q_len >= rows.checked_mul(row_bytes)? && n_scales >= rows.checked_mul(groups)?;
    enough.then_some(I4Layout { groups, row_bytes })
}
