//! Host matrix-vector kernels for x86-64 with AVX2 and FMA (picked at run time under
//! `std`): int8 (below), int4 ([`matvec_i4`]) and f32 ([`matvec_f32`]).
//!
//! int8:
//! Four rows share every input load. Per 32 columns and row: `VPMADDUBSW` on `|w|`
//! (unsigned, at most 128) and `x` carrying the sign of `w` (`VPSIGNB`) gives 16 pair sums
//! `w0 x0 + w1 x1`, exact because `|x| <= 127` (no pair exceeds 2 * 128 * 127 = 32,512 <
//! 2^15), then `VPMADDWD` by ones widens them into 8 i32 lanes: 5 instructions per 32 MACs.
//! An input holding -128 (never produced by `quant::quantize`, which maps into
//! `[-127, 127]`) takes the 16-column sign-extend + `VPMADDWD` path instead. Integer sums
//! are exact, so the result is bit-identical to the portable kernel whatever the order.

use core::arch::x86_64::{
    __m128, __m128i, __m256i, _mm256_abs_epi8, _mm256_add_epi16, _mm256_add_epi32, _mm256_add_ps,
    _mm256_and_si256, _mm256_broadcastsi128_si256, _mm256_castps256_ps128, _mm256_castsi256_si128,
    _mm256_cvtepi8_epi16, _mm256_extractf128_ps, _mm256_extracti128_si256, _mm256_fmadd_ps,
    _mm256_hadd_epi32, _mm256_loadu_ps, _mm256_loadu_si256, _mm256_madd_epi16,
    _mm256_maddubs_epi16, _mm256_permute4x64_epi64, _mm256_set1_epi16, _mm256_set1_epi8,
    _mm256_setr_epi32, _mm256_setr_epi8, _mm256_setzero_ps, _mm256_setzero_si256,
    _mm256_shuffle_epi8, _mm256_sign_epi8, _mm256_srlv_epi32, _mm256_sub_epi16, _mm256_xor_si256,
    _mm_add_epi32, _mm_add_ps, _mm_add_ss, _mm_and_si128, _mm_castsi128_ps, _mm_cvtepi32_ps,
    _mm_cvtsi128_si32, _mm_cvtss_f32, _mm_loadu_si128, _mm_movehl_ps, _mm_mul_ps, _mm_or_si128,
    _mm_set1_epi32, _mm_set1_ps, _mm_setr_epi32, _mm_setr_ps, _mm_setzero_ps, _mm_shuffle_epi32,
    _mm_shuffle_ps, _mm_slli_epi32, _mm_storeu_ps,
};

use crate::scales::{i4_layout, I4Layout, Scales};

/// Rows that share every input load.
const ROWS: usize = 4;

/// `y[r] = (w_r . x) as f32` for the row-major int8 matrix `w` of `y.len()` rows and
/// `x.len()` columns. Returns `false` (nothing written) if `w` is too short.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub unsafe fn matvec_i8(w: &[i8], x: &[i8], y: &mut [f32]) -> bool {
    let cols = x.len();
    let rows = y.len();
    if w.len() < rows * cols {
        return false;
    }
    let n16 = cols / 16 * 16;
    // The VPMADDUBSW path needs |x| <= 127.
    let n32 = if x.contains(&i8::MIN) {
        0
    } else {
        cols / 32 * 32
    };
    let ones = _mm256_set1_epi16(1);
    let (quads, rest) = y.split_at_mut(rows / 4 * 4);
    let xs = x.as_ptr();
    for (i, o) in quads.chunks_exact_mut(4).enumerate() {
        let base = 4 * i * cols;
        let p = w.as_ptr().wrapping_add(base);
        let mut acc = [_mm256_setzero_si256(); 4];
        let mut c = 0;
        while c < n32 {
            // SAFETY: c + 32 <= n32 <= cols, so the 32 bytes read from each of the four rows
            // and from `x` lie inside `w` and `x`; unaligned loads are allowed.
            unsafe {
                let xv = _mm256_loadu_si256(xs.add(c).cast::<__m256i>());
                for (r, a) in acc.iter_mut().enumerate() {
                    let wv = _mm256_loadu_si256(p.add(r * cols + c).cast::<__m256i>());
                    let pairs = _mm256_maddubs_epi16(_mm256_abs_epi8(wv), _mm256_sign_epi8(xv, wv));
                    *a = _mm256_add_epi32(*a, _mm256_madd_epi16(pairs, ones));
                }
            }
            c += 32;
        }
        while c < n16 {
            // SAFETY: c + 16 <= n16 <= cols, so the 16 bytes read from each of the four rows
            // (base + r * cols + c, r < 4) lie inside `w` (w.len() >= rows * cols) and those
            // of `x` inside `x`; unaligned loads are allowed.
            unsafe {
                let xv = _mm256_cvtepi8_epi16(_mm_loadu_si128(xs.add(c).cast::<__m128i>()));
                for (r, a) in acc.iter_mut().enumerate() {
                    let wp = p.add(r * cols + c).cast::<__m128i>();
                    let wv = _mm256_cvtepi8_epi16(_mm_loadu_si128(wp));
                    *a = _mm256_add_epi32(*a, _mm256_madd_epi16(wv, xv));
                }
            }
            c += 16;
        }
        for ((r, yo), a) in o.iter_mut().enumerate().zip(acc) {
            let row = w.get(base + r * cols..base + (r + 1) * cols).unwrap_or(&[]);
            *yo = hsum(a).wrapping_add(tail(row, x, n16)) as f32;
        }
    }
    let done = rows / 4 * 4;
    for (r, yo) in rest.iter_mut().enumerate() {
        let row = w
            .get((done + r) * cols..(done + r + 1) * cols)
            .unwrap_or(&[]);
        let mut a = _mm256_setzero_si256();
        let mut c = 0;
        while c < n32 {
            // SAFETY: as above, for one row.
            unsafe {
                let xv = _mm256_loadu_si256(xs.add(c).cast::<__m256i>());
                let wv = _mm256_loadu_si256(row.as_ptr().add(c).cast::<__m256i>());
                let pairs = _mm256_maddubs_epi16(_mm256_abs_epi8(wv), _mm256_sign_epi8(xv, wv));
                a = _mm256_add_epi32(a, _mm256_madd_epi16(pairs, ones));
            }
            c += 32;
        }
        while c < n16 {
            // SAFETY: as above, for one row.
            unsafe {
                let xv = _mm256_cvtepi8_epi16(_mm_loadu_si128(xs.add(c).cast::<__m128i>()));
                let wv = _mm256_cvtepi8_epi16(_mm_loadu_si128(row.as_ptr().add(c).cast()));
                a = _mm256_add_epi32(a, _mm256_madd_epi16(wv, xv));
            }
            c += 16;
        }
        *yo = hsum(a).wrapping_add(tail(row, x, n16)) as f32;
    }
    true
}

/// `y[r] = w_r . x + b[r]` for the row-major f32 matrix `w` (`y.len()` rows of `x.len()`
/// columns), summed in the order of `kernels::dot_f32_lanes` (16 lanes in two `VFMADD`
/// accumulators per row, four rows sharing every input load), so bit-identical to it and
/// to the NEON kernel. Returns `false` (nothing written) if `w` or `b` is too short.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn matvec_f32(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) -> bool {
    let (rows, cols) = (y.len(), x.len());
    if w.len() < rows * cols || b.len() < rows {
        return false;
    }
    let (quads, rest) = y.split_at_mut(rows / ROWS * ROWS);
    for (i, (o, bq)) in quads
        .chunks_exact_mut(ROWS)
        .zip(b.chunks_exact(ROWS))
        .enumerate()
    {
        // SAFETY: rows ROWS * i .. ROWS * (i + 1) are inside `w` (checked above).
        let d = unsafe { rows_f32::<ROWS>(w.as_ptr().add(ROWS * i * cols), x) };
        for ((yo, dv), &bv) in o.iter_mut().zip(d).zip(bq) {
            *yo = dv + bv;
        }
    }
    let done = rows / ROWS * ROWS;
    for (r, yo) in rest.iter_mut().enumerate() {
        // SAFETY: row done + r < rows is inside `w`.
        let [d] = unsafe { rows_f32::<1>(w.as_ptr().add((done + r) * cols), x) };
        *yo = d + b.get(done + r).copied().unwrap_or(0.0);
    }
    true
}

/// Strided 1D convolution in f32 (channels-last, `docs/runtime.md`): for each output
/// position `j < len_out`, `out[j * rows + r] = w_r . padded[j * step .. j * step + cols] +
/// b[r]`, `rows = b.len()`, each dot product summed exactly as [`matvec_f32`] sums it, so
/// the result is bit-identical to one [`matvec_f32`] call per position. The loops run the
/// other way round: each group of four rows (at most 3 KB of weights for the paper's
/// convs) goes over every position while its weights stay in L1, instead of every
/// position streaming the whole matrix from L2. Returns `false` (nothing written) if `w`,
/// `padded` or `out` is too short.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn conv_f32(
    w: &[f32],
    b: &[f32],
    cols: usize,
    padded: &[f32],
    step: usize,
    len_out: usize,
    out: &mut [f32],
) -> bool {
    let rows = b.len();
    let last_end = len_out.saturating_sub(1) * step + cols;
    if w.len() < rows * cols
        || out.len() < len_out * rows
        || (len_out > 0 && padded.len() < last_end)
    {
        return false;
    }
    let quads = rows / ROWS;
    for i in 0..quads {
        let bq = b.get(ROWS * i..ROWS * (i + 1)).unwrap_or(&[]);
        for j in 0..len_out {
            let (Some(x), Some(o)) = (
                padded.get(j * step..j * step + cols),
                out.get_mut(j * rows + ROWS * i..j * rows + ROWS * (i + 1)),
            ) else {
                continue;
            };
            // SAFETY: rows ROWS * i .. ROWS * (i + 1) <= rows are inside `w` (checked above).
            let d = unsafe { rows_f32::<ROWS>(w.as_ptr().add(ROWS * i * cols), x) };
            for ((yo, dv), &bv) in o.iter_mut().zip(d).zip(bq) {
                *yo = dv + bv;
            }
        }
    }
    for r in quads * ROWS..rows {
        let bv = b.get(r).copied().unwrap_or(0.0);
        for j in 0..len_out {
            let (Some(x), Some(yo)) = (
                padded.get(j * step..j * step + cols),
                out.get_mut(j * rows + r),
            ) else {
                continue;
            };
            // SAFETY: row r < rows is inside `w`.
            let [d] = unsafe { rows_f32::<1>(w.as_ptr().add(r * cols), x) };
            *yo = d + bv;
        }
    }
    true
}

/// f32 dot products of `R` consecutive rows (of `x.len()` columns, at `w`) with `x`.
///
/// # Safety
/// AVX2 and FMA; `R * x.len()` readable f32 at `w`.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn rows_f32<const R: usize>(w: *const f32, x: &[f32]) -> [f32; R] {
    let cols = x.len();
    let xs = x.as_ptr();
    let mut a = [[_mm256_setzero_ps(); 2]; R];
    let mut c = 0;
    while c + 16 <= cols {
        // SAFETY: columns c .. c + 16 <= cols of `x` and of rows r < R.
        unsafe {
            let x0 = _mm256_loadu_ps(xs.add(c));
            let x1 = _mm256_loadu_ps(xs.add(c + 8));
            for (r, [a0, a1]) in a.iter_mut().enumerate() {
                let p = w.add(r * cols + c);
                *a0 = _mm256_fmadd_ps(_mm256_loadu_ps(p), x0, *a0);
                *a1 = _mm256_fmadd_ps(_mm256_loadu_ps(p.add(8)), x1, *a1);
            }
        }
        c += 16;
    }
    let n16 = c;
    let mut out = [0.0f32; R];
    for (r, (o, [a0, a1])) in out.iter_mut().zip(a).enumerate() {
        // Lanes l + 8, then l + 4, then l + 2, then l + 1.
        let s = _mm256_add_ps(a0, a1);
        let t = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps::<1>(s));
        let u = _mm_add_ps(t, _mm_movehl_ps(t, t));
        let mut acc = _mm_cvtss_f32(_mm_add_ss(u, _mm_shuffle_ps::<1>(u, u)));
        let row = w.wrapping_add(r * cols);
        for cc in n16..cols {
            // SAFETY: column cc < cols of row r < R and of `x`.
            acc = unsafe { (*row.add(cc)).mul_add(*xs.add(cc), acc) };
        }
        *o = acc;
    }
    out
}

/// `y[r] = sum_g scale(r, g) * (w_r . x over group g)` for a grouped int4 matrix (`y.len()`
/// rows of `x.len()` columns, each row `ceil(cols / group)` groups of `group / 2` bytes,
/// two's complement nibbles, low nibble first).
///
/// Per block of 32 columns the inputs are split once, for four rows, into even and odd
/// columns (`VPSHUFB` + `VPERMQ`), and `8 (x_a + x_b)` per pair is taken once
/// (`VPMADDUBSW` by 8). Per row: one `VBROADCASTI128` of 16 weight bytes, `VPXOR` 0x88
/// (each nibble `q` becomes `q + 8` in `[0, 15]`), `VPSRLVD` (the upper half by 4: low
/// nibbles below, high nibbles above), `VPAND` 0x0F, `VPMADDUBSW` with the inputs (pairs of
/// at most 2 * 15 * 128, never saturating) and `VPSUBW` of the shared `8 (x_a + x_b)`:
/// exact 16-bit pair sums `q_a x_a + q_b x_b` (at most 2,048 in magnitude, so eight blocks
/// add up in 16 bits before `VPMADDWD` widens them). The group's four row sums come out of
/// one `VPHADDD` tree. Integer sums are exact and the f32 work per group is the reference's
/// `y += sum as f32 * scale`, so the result is bit-identical to the portable kernel.
///
/// Needs `group` a positive multiple of 32; returns `false` (nothing written) otherwise or
/// if `q` or `scales` is too short.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub unsafe fn matvec_i4(
    q: &[u8],
    scales: Scales<'_>,
    group: usize,
    x: &[i8],
    y: &mut [f32],
) -> bool {
    let (rows, cols) = (y.len(), x.len());
    let Some(I4Layout { groups, row_bytes }) = i4_layout(q.len(), scales.len(), group, rows, cols)
    else {
        return false;
    };
    let shape = I4Shape {
        row_bytes,
        groups,
        group,
    };
    let (quads, rest) = y.split_at_mut(rows / ROWS * ROWS);
    for (i, o) in quads.chunks_exact_mut(ROWS).enumerate() {
        // SAFETY: rows ROWS * i .. ROWS * (i + 1) and their scales exist (checked above).
        let d = unsafe { rows_i4::<ROWS>(q.as_ptr(), ROWS * i, &shape, scales, x) };
        o.copy_from_slice(&d);
    }
    let done = rows / ROWS * ROWS;
    for (r, yo) in rest.iter_mut().enumerate() {
        // SAFETY: as above, for row done + r < rows.
        let [d] = unsafe { rows_i4::<1>(q.as_ptr(), done + r, &shape, scales, x) };
        *yo = d;
    }
    true
}

/// Geometry of a grouped int4 matrix.
struct I4Shape {
    row_bytes: usize,
    groups: usize,
    group: usize,
}

/// Grouped int4 dot products of rows `first .. first + R` with `x`.
///
/// # Safety
/// AVX2; those rows' `row_bytes` bytes at `q` and `groups` scales each must exist.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn rows_i4<const R: usize>(
    q: *const u8,
    first: usize,
    s: &I4Shape,
    scales: Scales<'_>,
    x: &[i8],
) -> [f32; R] {
    let cols = x.len();
    let mut out = [0.0f32; R];
    let mut pad = [0i8; 32];
    // In each 128-bit lane: even bytes, then odd bytes.
    let split = _mm256_setr_epi8(
        0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5, 7, 9, 11, 13, 15, 0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5,
        7, 9, 11, 13, 15,
    );
    let flip = _mm256_set1_epi8(0x88u8 as i8);
    let low = _mm256_set1_epi8(0x0F);
    let eight = _mm256_set1_epi8(8);
    let ones = _mm256_set1_epi16(1);
    let shifts = _mm256_setr_epi32(0, 0, 0, 0, 4, 4, 4, 4);
    let mut tot4 = _mm_setzero_ps();
    for g in 0..s.groups {
        let mut acc = [_mm256_setzero_si256(); R];
        let mut acc16 = [_mm256_setzero_si256(); R];
        let start = g * s.group;
        let end = (start + s.group).min(cols);
        let mut c = start;
        let mut n = 0;
        while c < end {
            let xp = if c + 32 <= cols {
                x.as_ptr().wrapping_add(c)
            } else {
                for (p, &v) in pad.iter_mut().zip(x.get(c..).unwrap_or(&[])) {
                    *p = v;
                }
                pad.as_ptr()
            };
            // SAFETY: `xp` points at 32 readable bytes (x[c .. c + 32] or `pad`); each
            // weight load reads bytes c / 2 .. c / 2 + 16 of row first + r, inside its
            // groups * group / 2 bytes because c < groups * group is a block start.
            unsafe {
                let xv = _mm256_loadu_si256(xp.cast::<__m256i>());
                let xs = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_shuffle_epi8(xv, split));
                let xc = _mm256_maddubs_epi16(eight, xs);
                for (r, a) in acc16.iter_mut().enumerate() {
                    let wp = q.add((first + r) * s.row_bytes + c / 2).cast::<__m128i>();
                    let wv = _mm256_broadcastsi128_si256(_mm_loadu_si128(wp));
                    let u = _mm256_and_si256(
                        _mm256_srlv_epi32(_mm256_xor_si256(wv, flip), shifts),
                        low,
                    );
                    let pairs = _mm256_sub_epi16(_mm256_maddubs_epi16(u, xs), xc);
                    *a = _mm256_add_epi16(*a, pairs);
                }
            }
            c += 32;
            n += 1;
            if n == 8 || c >= end {
                for (a, a16) in acc.iter_mut().zip(acc16.iter_mut()) {
                    *a = _mm256_add_epi32(*a, _mm256_madd_epi16(*a16, ones));
                    *a16 = _mm256_setzero_si256();
                }
                n = 0;
            }
        }
        if let Ok(a4) = <[__m256i; 4]>::try_from(&acc[..]) {
            // Four rows at once: the same convert, multiply and add per lane as below.
            let sums = _mm_cvtepi32_ps(reduce4(a4));
            let sc = scales4(scales, first * s.groups + g, s.groups);
            tot4 = _mm_add_ps(tot4, _mm_mul_ps(sums, sc));
        } else {
            let sums = reduce::<R>(acc);
            for (r, (o, sum)) in out.iter_mut().zip(sums).enumerate() {
                *o += sum as f32 * scales.get((first + r) * s.groups + g);
            }
        }
    }
    if R == 4 {
        let mut v = [0.0f32; 4];
        // SAFETY: `v` holds 16 writable bytes.
        unsafe { _mm_storeu_ps(v.as_mut_ptr(), tot4) };
        for (o, vv) in out.iter_mut().zip(v) {
            *o = vv;
        }
    }
    out
}

/// The lane sums of four accumulators, through one `VPHADDD` tree.
#[inline]
#[target_feature(enable = "avx2")]
fn reduce4([a0, a1, a2, a3]: [__m256i; 4]) -> __m128i {
    let h = _mm256_hadd_epi32(_mm256_hadd_epi32(a0, a1), _mm256_hadd_epi32(a2, a3));
    _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256::<1>(h))
}

/// The lane sums of `R` accumulators, one by one.
#[inline]
#[target_feature(enable = "avx2")]
fn reduce<const R: usize>(acc: [__m256i; R]) -> [i32; R] {
    let mut out = [0i32; R];
    for (o, a) in out.iter_mut().zip(acc) {
        *o = hsum(a);
    }
    out
}

/// Scales `i`, `i + stride`, `i + 2 stride`, `i + 3 stride` as f32 lanes (0 when out of
/// range, as `Scales::get`); f16 through the same bit operations and exact multiply as
/// `half::f16_to_f32`.
#[inline]
#[target_feature(enable = "avx2")]
fn scales4(s: Scales<'_>, i: usize, stride: usize) -> __m128 {
    let at = |k: usize| i + k * stride;
    match s {
        Scales::F32(v) => {
            let g = |k: usize| v.get(at(k)).copied().unwrap_or(0.0);
            _mm_setr_ps(g(0), g(1), g(2), g(3))
        }
        Scales::F16(v) => {
            let g = |k: usize| v.get(at(k)).copied().unwrap_or(0) as i32;
            let h = _mm_setr_epi32(g(0), g(1), g(2), g(3));
            let sign = _mm_slli_epi32::<16>(_mm_and_si128(h, _mm_set1_epi32(0x8000)));
            let rest = _mm_slli_epi32::<13>(_mm_and_si128(h, _mm_set1_epi32(0x7fff)));
            // 2^112, exactly.
            let scale = _mm_set1_ps(f32::from_bits((127 + 112) << 23));
            _mm_mul_ps(_mm_castsi128_ps(_mm_or_si128(sign, rest)), scale)
        }
    }
}

/// Sum of the eight i32 lanes.
#[inline]
#[target_feature(enable = "avx2")]
fn hsum(a: __m256i) -> i32 {
    let s = _mm_add_epi32(_mm256_castsi256_si128(a), _mm256_extracti128_si256::<1>(a));
    let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b01_00_11_10>(s));
    let s = _mm_add_epi32(s, _mm_shuffle_epi32::<0b10_11_00_01>(s));
    _mm_cvtsi128_si32(s)
}

/// Scalar products of the columns from `from` on.
#[inline]
fn tail(row: &[i8], x: &[i8], from: usize) -> i32 {
    let (r, x) = (row.get(from..).unwrap_or(&[]), x.get(from..).unwrap_or(&[]));
    r.iter().zip(x).map(|(&a, &b)| a as i32 * b as i32).sum()
}

#[cfg(test)]
mod tests {
    #[test]
    fn equals_plain_dot() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let shapes = [(1, 5), (4, 16), (5, 34), (7, 160), (8, 11520), (3, 0)];
        // SAFETY: AVX2 checked above.
        unsafe { crate::kernels::check_matvec_i8(super::matvec_i8, &shapes) };
    }

    #[test]
    fn f32_equals_lane_reference() {
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        // SAFETY: AVX2 and FMA checked above.
        crate::kernels::check_matvec_f32(&|w, x, b, y| unsafe { super::matvec_f32(w, x, b, y) });
    }

    #[test]
    fn conv_f32_equals_matvec_per_position() {
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        let mut s = 41u32;
        let mut r = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1u32 << 23) as f32 - 1.0
        };
        // (rows, c_in, kernel, stride, len_out): the paper's three convs, ragged rows and
        // windows that are not a multiple of 16 columns.
        for (rows, c_in, k, stride, len_out) in [
            (32, 1, 5, 2, 180),
            (64, 32, 5, 2, 90),
            (128, 64, 3, 1, 90),
            (7, 3, 3, 1, 11),
            (5, 6, 5, 2, 4),
        ] {
            let cols = k * c_in;
            let step = stride * c_in;
            let w: Vec<f32> = (0..rows * cols).map(|_| r()).collect();
            let b: Vec<f32> = (0..rows).map(|_| r()).collect();
            let padded: Vec<f32> = (0..(len_out - 1) * step + cols).map(|_| r()).collect();
            let mut want = vec![0.0f32; len_out * rows];
            for (j, y) in want.chunks_exact_mut(rows).enumerate() {
                let x = &padded[j * step..j * step + cols];
                // SAFETY: AVX2 and FMA checked above.
                assert!(unsafe { super::matvec_f32(&w, x, &b, y) });
            }
            let mut got = vec![f32::NAN; len_out * rows];
            // SAFETY: as above.
            assert!(unsafe { super::conv_f32(&w, &b, cols, &padded, step, len_out, &mut got) });
            let same = got
                .iter()
                .zip(&want)
                .all(|(g, w)| g.to_bits() == w.to_bits());
            assert!(same, "rows {rows} c_in {c_in} k {k} stride {stride}");
            // Too short an input or output: nothing written.
            let mut short = vec![0.0f32; len_out * rows - 1];
            // SAFETY: as above.
            assert!(!unsafe { super::conv_f32(&w, &b, cols, &padded, step, len_out, &mut short) });
            assert!(short.iter().all(|&v| v == 0.0));
            // SAFETY: as above.
            let cut = &padded[..padded.len() - 1];
            assert!(!unsafe { super::conv_f32(&w, &b, cols, cut, step, len_out, &mut got) });
        }
    }

    #[test]
    fn int4_equals_plain() {
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        // SAFETY: AVX2 checked above.
        crate::kernels::check_matvec_i4(&|q, s, g, x, y| unsafe {
            super::matvec_i4(q, s, g, x, y)
        });
    }
}
