//! Host int8 and int4 matrix-vector kernels for x86-64 with AVX-512 VNNI (picked at run
//! time under `std`, before the AVX2 ones in `avx2.rs`): int8 below, int4 in
//! [`matvec_i4`].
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
    __m128i, __m512, __m512i, _mm512_add_epi32, _mm512_add_ps, _mm512_and_si512,
    _mm512_castsi128_si512, _mm512_castsi512_ps, _mm512_cmplt_epi32_mask, _mm512_cvtepi32_ps,
    _mm512_dpbusd_epi32, _mm512_i32gather_ps, _mm512_inserti32x4, _mm512_loadu_si512,
    _mm512_mask_i32gather_epi32, _mm512_maskz_loadu_epi8, _mm512_mul_ps, _mm512_or_si512,
    _mm512_permutex2var_epi64, _mm512_permutexvar_epi64, _mm512_reduce_add_epi32,
    _mm512_set1_epi32, _mm512_set1_epi8, _mm512_set1_ps, _mm512_set4_epi32, _mm512_setr_epi32,
    _mm512_setr_epi64, _mm512_setzero_ps, _mm512_setzero_si512, _mm512_shuffle_epi8,
    _mm512_shuffle_i64x2, _mm512_slli_epi32, _mm512_srli_epi16, _mm512_storeu_ps, _mm512_sub_epi32,
    _mm512_ternarylogic_epi32, _mm512_unpackhi_epi32, _mm512_unpackhi_epi64, _mm512_unpacklo_epi32,
    _mm512_unpacklo_epi64, _mm512_xor_si512, _mm_loadu_si128,
};

use crate::scales::{i4_layout, I4Layout, Scales};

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

/// Rows of one int4 tile: one i32 / f32 lane each.
const TILE: usize = 16;

/// Geometry of a grouped int4 matrix, as [`matvec_i4`] walks it.
struct I4Shape {
    /// Rows of the matrix.
    rows: usize,
    /// Bytes per row (whole groups, zero-padded past the last column).
    row_bytes: usize,
    /// Groups per row.
    groups: usize,
    /// Blocks of 32 columns per group.
    per_group: usize,
    /// Blocks of 32 columns that hold at least one input (`ceil(cols / 32)`).
    blocks: usize,
}

/// Grouped int4 matrix-vector product: `y[r] = sum_g (w_rg . x_g) as f32 * scale[r * groups
/// + g]`, the terms added in group order from 0.0, exactly as the portable kernel
/// (`linear::dot_i4`) and the AVX2 one compute it. `q` holds `y.len()` rows of
/// `ceil(cols / group) * group / 2` bytes (two's complement nibbles, column `2 i` in the
/// low nibble of byte `i`), `x` the `cols` quantised inputs; `group` is a multiple of 32.
/// Returns `false` (nothing written) when a length or the group does not fit.
///
/// Sixteen rows go at once, one per lane. Per 32-column block and row, the 16 weight bytes
/// are split into their low and high nibbles by one `VPTERNLOGD` each (the high ones after
/// a `VPSRLW` by 4), which also flips the sign bit, so every weight `q` reads as the
/// unsigned `q + 8`, and two `VPDPBUSD` multiply them with the inputs of the even and odd
/// columns (split once for all sixteen rows). The excess `8 sum(x)` is the same for every
/// row: it starts each accumulator, negated. Four blocks of a row fill one 512-bit
/// register (the last one to three blocks of a row go one at a time, four rows per
/// register); the sixteen rows' four lanes per block are added by one shuffle tree into
/// one vector per block, group sums are added in i32 (exact, whatever the order), and each
/// group is then converted, multiplied by its sixteen scales (one gather) and added to the
/// row totals, in group order: lane by lane the reference's f32 operations.
///
/// # Safety
/// The CPU must support AVX-512 F, BW and VNNI.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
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
    // Scale indices travel in i32 lanes.
    if scales.len() > i32::MAX as usize {
        return false;
    }
    let s = I4Shape {
        rows,
        row_bytes,
        groups,
        per_group: group / 32,
        blocks: cols.div_ceil(32),
    };
    for (t, out) in y.chunks_mut(TILE).enumerate() {
        // SAFETY: rows TILE * t .. TILE * t + out.len() exist, with their scales (checked
        // above); the CPU is the caller's promise.
        let tot = unsafe { tile_i4(q, &s, scales, x, TILE * t) };
        let mut v = [0.0f32; TILE];
        // SAFETY: `v` holds 64 writable bytes.
        unsafe { _mm512_storeu_ps(v.as_mut_ptr(), tot) };
        for (o, vv) in out.iter_mut().zip(v) {
            *o = vv;
        }
    }
    true
}

/// The row totals of rows `first .. first + 16` (rows past the last repeat the last one).
///
/// # Safety
/// AVX-512 F, BW, VNNI; `first < s.rows`, `q` holds `s.rows * s.row_bytes` bytes and
/// `scales` at least `s.rows * s.groups` values, fewer than 2^31.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
unsafe fn tile_i4(q: &[u8], s: &I4Shape, scales: Scales<'_>, x: &[i8], first: usize) -> __m512 {
    let rows: [usize; TILE] = core::array::from_fn(|i| (first + i).min(s.rows.saturating_sub(1)));
    // Each row's first scale, as i32 (in range: checked by the caller).
    let base = _mm512_setr_epi32(
        (rows[0] * s.groups) as i32,
        (rows[1] * s.groups) as i32,
        (rows[2] * s.groups) as i32,
        (rows[3] * s.groups) as i32,
        (rows[4] * s.groups) as i32,
        (rows[5] * s.groups) as i32,
        (rows[6] * s.groups) as i32,
        (rows[7] * s.groups) as i32,
        (rows[8] * s.groups) as i32,
        (rows[9] * s.groups) as i32,
        (rows[10] * s.groups) as i32,
        (rows[11] * s.groups) as i32,
        (rows[12] * s.groups) as i32,
        (rows[13] * s.groups) as i32,
        (rows[14] * s.groups) as i32,
        (rows[15] * s.groups) as i32,
    );
    let last = s.rows.saturating_sub(1);
    let wp: [*const u8; TILE] =
        core::array::from_fn(|i| q.as_ptr().wrapping_add((first + i).min(last) * s.row_bytes));
    let k = Consts::new();
    let mut tot = _mm512_setzero_ps();
    let mut gacc = _mm512_setzero_si512();
    let mut in_group = 0;
    let mut g = 0i32;
    let mut b = 0;
    while b < s.blocks {
        let four = b + 4 <= s.blocks;
        let sums = if four {
            // SAFETY: blocks b .. b + 4 lie inside every row (b + 4 <= blocks <= row_bytes /
            // 16); `x` is read masked to its length.
            unsafe { step4(&wp, b, x, &k) }
        } else {
            // SAFETY: as above, for block b < blocks.
            let v = unsafe { step1(&wp, b, x, &k) };
            [
                v,
                _mm512_setzero_si512(),
                _mm512_setzero_si512(),
                _mm512_setzero_si512(),
            ]
        };
        let n = if four { 4 } else { 1 };
        for v in sums.into_iter().take(n) {
            gacc = _mm512_add_epi32(gacc, v);
            in_group += 1;
            b += 1;
            if in_group == s.per_group || b == s.blocks {
                let idx = _mm512_add_epi32(base, _mm512_set1_epi32(g));
                // SAFETY: every lane's index r * groups + g < rows * groups <= the scales.
                let sc = unsafe { gather_scales(scales, idx) };
                tot = _mm512_add_ps(tot, _mm512_mul_ps(_mm512_cvtepi32_ps(gacc), sc));
                gacc = _mm512_setzero_si512();
                in_group = 0;
                g += 1;
            }
        }
    }
    tot
}

/// Constants of the nibble unpack.
struct Consts {
    /// 0x0F in every byte.
    low: __m512i,
    /// 0x08 in every byte (the nibble's sign bit).
    sign: __m512i,
    /// 8 in every byte: `8 x` summed per lane is the excess of `q + 8`.
    eight: __m512i,
    /// In each 128-bit lane: the even bytes, then the odd ones.
    split: __m512i,
}

impl Consts {
    #[inline]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn new() -> Consts {
        let split = _mm512_set4_epi32(0x0f0d_0b09, 0x0705_0301, 0x0e0c_0a08, 0x0604_0200);
        Consts {
            low: _mm512_set1_epi8(0x0F),
            sign: _mm512_set1_epi8(0x08),
            eight: _mm512_set1_epi8(8),
            split,
        }
    }
}

/// `(w & 0x0F) ^ 0x08` bytewise: the low nibble `q` as `q + 8`.
const LOW_FLIP: i32 = 0x6A;

/// The unsigned low and high nibbles (`q + 8`) of 64 weight bytes.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn nibbles(w: __m512i, k: &Consts) -> (__m512i, __m512i) {
    let lo = _mm512_ternarylogic_epi32::<LOW_FLIP>(w, k.low, k.sign);
    let hi = _mm512_ternarylogic_epi32::<LOW_FLIP>(_mm512_srli_epi16::<4>(w), k.low, k.sign);
    (lo, hi)
}

/// The 64 inputs of columns `c ..` (zero past the end of `x`), each 128-bit lane split into
/// its even and odd columns (one 64-bit half each).
///
/// # Safety
/// AVX-512 F, BW.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn load_split(x: &[i8], c: usize, k: &Consts) -> __m512i {
    let n = x.len().saturating_sub(c).min(64);
    let mask = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
    // SAFETY: the mask selects only bytes c .. c + n, inside `x`; masked-off bytes are
    // not accessed (fault suppression), so the pointer may point past the end.
    let v = unsafe { _mm512_maskz_loadu_epi8(mask, x.as_ptr().wrapping_add(c)) };
    _mm512_shuffle_epi8(v, k.split)
}

/// `-(8 sum(x))` over each group of four bytes of the even and odd inputs: the start of
/// every row's accumulator.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
fn excess(xe: __m512i, xo: __m512i, k: &Consts) -> __m512i {
    let c = _mm512_dpbusd_epi32(_mm512_setzero_si512(), k.eight, xe);
    let c = _mm512_dpbusd_epi32(c, k.eight, xo);
    _mm512_sub_epi32(_mm512_setzero_si512(), c)
}

/// The block sums of blocks `b .. b + 4` for the sixteen rows at `wp` (one vector per
/// block, one lane per row).
///
/// # Safety
/// AVX-512 F, BW, VNNI; each row at `wp` holds bytes `16 b .. 16 b + 64`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
unsafe fn step4(wp: &[*const u8; TILE], b: usize, x: &[i8], k: &Consts) -> [__m512i; 4] {
    // SAFETY: the CPU is the caller's promise; `load_split` masks to `x`.
    let (p, r) = unsafe { (load_split(x, 32 * b, k), load_split(x, 32 * b + 64, k)) };
    // Block j of the four in 128-bit lane j: even columns, odd columns.
    let xe = _mm512_permutex2var_epi64(p, _mm512_setr_epi64(0, 2, 4, 6, 8, 10, 12, 14), r);
    let xo = _mm512_permutex2var_epi64(p, _mm512_setr_epi64(1, 3, 5, 7, 9, 11, 13, 15), r);
    let neg = excess(xe, xo, k);
    let mut acc = [neg; TILE];
    for (a, &w) in acc.iter_mut().zip(wp) {
        // SAFETY: 64 readable bytes at w + 16 b (the caller's promise).
        let wv = unsafe { _mm512_loadu_si512(w.wrapping_add(16 * b).cast::<__m512i>()) };
        let (lo, hi) = nibbles(wv, k);
        *a = _mm512_dpbusd_epi32(_mm512_dpbusd_epi32(*a, lo, xe), hi, xo);
    }
    // acc[r] lane 4 j + l: row r, block b + j, part l. Add the four parts per row and block
    // and gather the rows: pairs of rows, then quads, then one 4 x 4 transpose of lanes.
    let [a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15] = acc;
    let [p0, p1, p2, p3, p4, p5, p6, p7] = [
        pair32(a0, a1),
        pair32(a2, a3),
        pair32(a4, a5),
        pair32(a6, a7),
        pair32(a8, a9),
        pair32(a10, a11),
        pair32(a12, a13),
        pair32(a14, a15),
    ];
    // q[m] lane 4 j + i: row 4 m + i, block b + j.
    let q = [
        pair64(p0, p1),
        pair64(p2, p3),
        pair64(p4, p5),
        pair64(p6, p7),
    ];
    let t0 = _mm512_shuffle_i64x2::<0b01_00_01_00>(q[0], q[1]);
    let t1 = _mm512_shuffle_i64x2::<0b11_10_11_10>(q[0], q[1]);
    let t2 = _mm512_shuffle_i64x2::<0b01_00_01_00>(q[2], q[3]);
    let t3 = _mm512_shuffle_i64x2::<0b11_10_11_10>(q[2], q[3]);
    [
        _mm512_shuffle_i64x2::<0b10_00_10_00>(t0, t2),
        _mm512_shuffle_i64x2::<0b11_01_11_01>(t0, t2),
        _mm512_shuffle_i64x2::<0b10_00_10_00>(t1, t3),
        _mm512_shuffle_i64x2::<0b11_01_11_01>(t1, t3),
    ]
}

/// The block sums of block `b` for the sixteen rows at `wp`, one lane per row.
///
/// # Safety
/// AVX-512 F, BW, VNNI; each row at `wp` holds bytes `16 b .. 16 b + 16`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
unsafe fn step1(wp: &[*const u8; TILE], b: usize, x: &[i8], k: &Consts) -> __m512i {
    // SAFETY: the CPU is the caller's promise; `load_split` masks to `x`.
    let p = unsafe { load_split(x, 32 * b, k) };
    // The block's even and odd columns in every 128-bit lane.
    let xe = _mm512_permutexvar_epi64(_mm512_setr_epi64(0, 2, 0, 2, 0, 2, 0, 2), p);
    let xo = _mm512_permutexvar_epi64(_mm512_setr_epi64(1, 3, 1, 3, 1, 3, 1, 3), p);
    let neg = excess(xe, xo, k);
    let [w0, w1, w2, w3, w4, w5, w6, w7, w8, w9, w10, w11, w12, w13, w14, w15] = *wp;
    // c_j lane 4 c + l: row 4 c + j, part l.
    let [c0, c1, c2, c3] = [
        [w0, w4, w8, w12],
        [w1, w5, w9, w13],
        [w2, w6, w10, w14],
        [w3, w7, w11, w15],
    ]
    .map(|[r0, r1, r2, r3]| {
        let at = |w: *const u8| -> __m128i {
            // SAFETY: 16 readable bytes at the row's block b (the caller's promise).
            unsafe { _mm_loadu_si128(w.wrapping_add(16 * b).cast::<__m128i>()) }
        };
        let w = _mm512_inserti32x4::<1>(_mm512_castsi128_si512(at(r0)), at(r1));
        let w = _mm512_inserti32x4::<3>(_mm512_inserti32x4::<2>(w, at(r2)), at(r3));
        let (lo, hi) = nibbles(w, k);
        _mm512_dpbusd_epi32(_mm512_dpbusd_epi32(neg, lo, xe), hi, xo)
    });
    pair64(pair32(c0, c1), pair32(c2, c3))
}

/// Per 128-bit lane of `a` and `b`: `[a0 + a2, b0 + b2, a1 + a3, b1 + b3]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn pair32(a: __m512i, b: __m512i) -> __m512i {
    _mm512_add_epi32(_mm512_unpacklo_epi32(a, b), _mm512_unpackhi_epi32(a, b))
}

/// Per 128-bit lane of `a` and `b`: `[a0 + a2, a1 + a3, b0 + b2, b1 + b3]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn pair64(a: __m512i, b: __m512i) -> __m512i {
    _mm512_add_epi32(_mm512_unpacklo_epi64(a, b), _mm512_unpackhi_epi64(a, b))
}

/// The scales at the sixteen indices `idx` as f32; f16 through the bit operations and
/// exact multiply of `half::f16_to_f32`.
///
/// # Safety
/// AVX-512 F; every index is below the number of scales.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn gather_scales(s: Scales<'_>, idx: __m512i) -> __m512 {
    match s {
        // SAFETY: each lane reads the 4 bytes of scale idx[i], inside the slice.
        Scales::F32(v) => unsafe { _mm512_i32gather_ps::<4>(idx, v.as_ptr()) },
        Scales::F16(v) => {
            // A 32-bit gather reads scale i and i + 1: the lanes at the last scale (whose
            // successor is out of range) take it from `last` instead.
            let last = v.last().copied().unwrap_or(0) as i32;
            let inside = _mm512_cmplt_epi32_mask(idx, _mm512_set1_epi32(last_index(v.len())));
            // SAFETY: lanes in `inside` read scales idx[i] and idx[i] + 1 < v.len(); the
            // others are not read.
            let h = unsafe {
                _mm512_mask_i32gather_epi32::<2>(
                    _mm512_set1_epi32(last),
                    inside,
                    idx,
                    v.as_ptr().cast(),
                )
            };
            let sign = _mm512_slli_epi32::<16>(_mm512_and_si512(h, _mm512_set1_epi32(0x8000)));
            let rest = _mm512_slli_epi32::<13>(_mm512_and_si512(h, _mm512_set1_epi32(0x7fff)));
            // 2^112, exactly.
            let scale = _mm512_set1_ps(f32::from_bits((127 + 112) << 23));
            _mm512_mul_ps(_mm512_castsi512_ps(_mm512_or_si512(sign, rest)), scale)
        }
    }
}

/// `len - 1` as i32 (`len` is below 2^31, checked by [`matvec_i4`]).
#[inline]
fn last_index(len: usize) -> i32 {
    len.saturating_sub(1) as i32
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

    #[test]
    fn int4_equals_plain() {
        if !super::supported() {
            return;
        }
        // SAFETY: support checked above.
        crate::kernels::check_matvec_i4(&|q, s, g, x, y| unsafe {
            super::matvec_i4(q, s, g, x, y)
        });
    }
}
