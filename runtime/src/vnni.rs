//! Host int8 matrix-vector kernel for x86-64 with AVX-512 VNNI (picked at run time under
//! `std`, before the AVX2 one in `avx2.rs`).
//!
//! `VPDPBUSD` multiplies 64 unsigned bytes by 64 signed bytes and adds each group of four
//! products into one of 16 i32 lanes: one instruction per 64 MACs. The weights are signed,
//! so each weight byte is flipped to `w + 128` (an XOR with 0x80, in `[0, 255]`) and the
//! excess `128 * sum(x)`, the same for every row, is subtracted once at the end:
//! `sum((w + 128) x) - 128 sum(x) = sum(w x)`. Every product is at most 255 * 128, so the
//! lanes are exact for any row shorter than 2^31 / (255 * 128) = 65,793 columns, far above
//! the 11,520 of the widest layer; integer sums are exact, so the result is bit-identical
//! to the portable kernel. The last partial block of 64 columns uses masked loads, whose
//! zeroed input lanes contribute nothing whatever the weight.

use core::arch::x86_64::{
    __m512i, _mm512_dpbusd_epi32, _mm512_loadu_si512, _mm512_maskz_loadu_epi8,
    _mm512_reduce_add_epi32, _mm512_set1_epi8, _mm512_setzero_si512, _mm512_xor_si512,
};

/// Rows that share every input load.
const ROWS: usize = 4;

/// `y[r] = (w_r . x) as f32` for the row-major int8 matrix `w` of `y.len()` rows and
/// `x.len()` columns. Returns `false` (nothing written) if `w` is too short or a row is too
/// long for exact i32 lanes.
///
/// # Safety
/// The CPU must support AVX-512 F, BW and VNNI.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub unsafe fn matvec_i8(w: &[i8], x: &[i8], y: &mut [f32]) -> bool {
    let cols = x.len();
    let rows = y.len();
    if w.len() < rows * cols || cols > 65_000 {
        return false;
    }
    let excess = 128i32.wrapping_mul(x.iter().map(|&v| v as i32).sum::<i32>());
    let flip = _mm512_set1_epi8(i8::MIN);
    let full = cols / 64 * 64;
    // Mask of the `cols - full` valid bytes of the last block (0 when there is none).
    let last: u64 = match cols - full {
        0 => 0,
        n => (1u64 << n) - 1,
    };
    let xs = x.as_ptr();
    let wp = w.as_ptr();
    let (blocks, rest) = y.split_at_mut(rows / ROWS * ROWS);
    for (i, out) in blocks.chunks_exact_mut(ROWS).enumerate() {
        let base = ROWS * i * cols;
        let mut acc = [_mm512_setzero_si512(); ROWS];
        let mut c = 0;
        while c < full {
            // SAFETY: c + 64 <= full <= cols, so the 64 bytes read from `x` and from each of
            // the rows base + r * cols (r < ROWS, row index < rows) lie inside `x` and `w`
            // (w.len() >= rows * cols); unaligned loads are allowed.
            unsafe {
                let xv = _mm512_loadu_si512(xs.add(c).cast::<__m512i>());
                for (r, a) in acc.iter_mut().enumerate() {
                    let wv = _mm512_loadu_si512(wp.add(base + r * cols + c).cast::<__m512i>());
                    *a = _mm512_dpbusd_epi32(*a, _mm512_xor_si512(wv, flip), xv);
                }
            }
            c += 64;
        }
        if last != 0 {
            // SAFETY: masked loads touch only the `cols - full` bytes that the mask selects,
            // all inside the row and inside `x`.
            unsafe {
                let xv = _mm512_maskz_loadu_epi8(last, xs.add(full));
                for (r, a) in acc.iter_mut().enumerate() {
                    let wv = _mm512_maskz_loadu_epi8(last, wp.add(base + r * cols + full));
                    *a = _mm512_dpbusd_epi32(*a, _mm512_xor_si512(wv, flip), xv);
                }
            }
        }
        for (yo, a) in out.iter_mut().zip(acc) {
            *yo = _mm512_reduce_add_epi32(a).wrapping_sub(excess) as f32;
        }
    }
    let done = rows / ROWS * ROWS;
    for (r, yo) in rest.iter_mut().enumerate() {
        let base = (done + r) * cols;
        let mut a = _mm512_setzero_si512();
        let mut c = 0;
        while c < full {
            // SAFETY: as above, for one row.
            unsafe {
                let xv = _mm512_loadu_si512(xs.add(c).cast::<__m512i>());
                let wv = _mm512_loadu_si512(wp.add(base + c).cast::<__m512i>());
                a = _mm512_dpbusd_epi32(a, _mm512_xor_si512(wv, flip), xv);
            }
            c += 64;
        }
        if last != 0 {
            // SAFETY: as above, for one row.
            unsafe {
                let xv = _mm512_maskz_loadu_epi8(last, xs.add(full));
                let wv = _mm512_maskz_loadu_epi8(last, wp.add(base + full));
                a = _mm512_dpbusd_epi32(a, _mm512_xor_si512(wv, flip), xv);
            }
        }
        *yo = _mm512_reduce_add_epi32(a).wrapping_sub(excess) as f32;
    }
    true
}

/// Whether this CPU can run [`matvec_i8`].
pub fn supported() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512bw")
        && std::is_x86_feature_detected!("avx512vnni")
}

#[cfg(test)]
mod tests {
    #[test]
    fn equals_plain_dot() {
        if !super::supported() {
            return;
        }
        let shapes = [
            (1, 5),
            (4, 64),
            (5, 34),
            (7, 160),
            (9, 192),
            (8, 11520),
            (3, 0),
            (6, 127),
        ];
        // SAFETY: support checked above.
        unsafe { crate::kernels::check_matvec_i8(super::matvec_i8, &shapes) };
    }
}
