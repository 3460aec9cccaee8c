//! Host int8 matrix-vector kernel (x86-64 with AVX2, picked at run time under `std`).
//!
//! Four rows share every input load. Per 32 columns and row: `VPMADDUBSW` on `|w|`
//! (unsigned, at most 128) and `x` carrying the sign of `w` (`VPSIGNB`) gives 16 pair sums
//! `w0 x0 + w1 x1`, exact because `|x| <= 127` (no pair exceeds 2 * 128 * 127 = 32,512 <
//! 2^15), then `VPMADDWD` by ones widens them into 8 i32 lanes: 5 instructions per 32 MACs.
//! An input holding -128 (never produced by `quant::quantize`, which maps into
//! `[-127, 127]`) takes the 16-column sign-extend + `VPMADDWD` path instead. Integer sums
//! are exact, so the result is bit-identical to the portable kernel whatever the order.

use core::arch::x86_64::{
    __m128i, __m256i, _mm256_abs_epi8, _mm256_add_epi32, _mm256_castsi256_si128,
    _mm256_cvtepi8_epi16, _mm256_extracti128_si256, _mm256_loadu_si256, _mm256_madd_epi16,
    _mm256_maddubs_epi16, _mm256_set1_epi16, _mm256_setzero_si256, _mm256_sign_epi8, _mm_add_epi32,
    _mm_cvtsi128_si32, _mm_loadu_si128, _mm_shuffle_epi32,
};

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

/// Checks an int8 matrix-vector kernel against the plain integer dot product, exactly, on
/// random matrices of the given shapes: once with inputs in [-127, 127] (what
/// `quant::quantize` produces, the AVX2 kernel's `VPMADDUBSW` path) and once with -128 as
/// the first input and weight (its fallback, and the value `VPDPBUSD`'s offset must cover).
///
/// # Safety
/// The CPU must support what `kernel` needs.
#[cfg(test)]
pub(crate) unsafe fn check_matvec_i8(
    kernel: unsafe fn(&[i8], &[i8], &mut [f32]) -> bool,
    shapes: &[(usize, usize)],
) {
    let mut s = 17u32;
    let mut r = || {
        s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        ((s >> 24) as u8 as i8).max(-127)
    };
    for extremes in [false, true] {
        for &(rows, cols) in shapes {
            let mut w: Vec<i8> = (0..rows * cols).map(|_| r()).collect();
            let mut x: Vec<i8> = (0..cols).map(|_| r()).collect();
            if extremes {
                for v in [x.first_mut(), w.first_mut()].into_iter().flatten() {
                    *v = -128;
                }
            }
            let mut y = vec![0.0f32; rows];
            // SAFETY: the caller vouches for the CPU.
            assert!(unsafe { kernel(&w, &x, &mut y) }, "{rows} x {cols}");
            for (i, yv) in y.iter().enumerate() {
                let want: i32 = (0..cols)
                    .map(|c| w[i * cols + c] as i32 * x[c] as i32)
                    .sum();
                assert_eq!(
                    *yv, want as f32,
                    "{rows} x {cols} row {i}, -128: {extremes}"
                );
            }
        }
    }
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
        unsafe { super::check_matvec_i8(super::matvec_i8, &shapes) };
    }
}
