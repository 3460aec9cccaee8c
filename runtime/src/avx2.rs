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
//! Where the row length is a whole number of 16-column blocks, four rows' sums come out of
//! one `VPHADDD` tree and one conversion (the conv windows: a few hundred columns, where
//! eight scalar reductions per four rows were a fifth of the work).

use core::arch::x86_64::{
    __m128, __m128i, __m256, __m256i, _mm256_abs_epi8, _mm256_add_epi16, _mm256_add_epi32,
    _mm256_add_ps, _mm256_and_ps, _mm256_and_si256, _mm256_broadcastsi128_si256,
    _mm256_castps256_ps128, _mm256_castps_si256, _mm256_castsi256_ps, _mm256_castsi256_si128,
    _mm256_cmp_ps, _mm256_cvtepi32_ps, _mm256_cvtepi8_epi16, _mm256_cvtepu16_epi32,
    _mm256_cvttps_epi32, _mm256_extractf128_ps, _mm256_extracti128_si256, _mm256_fmadd_ps,
    _mm256_hadd_epi32, _mm256_loadu_ps, _mm256_loadu_si256, _mm256_madd_epi16,
    _mm256_maddubs_epi16, _mm256_max_ps, _mm256_min_ps, _mm256_mul_ps, _mm256_mullo_epi32,
    _mm256_or_ps, _mm256_or_si256, _mm256_packs_epi16, _mm256_packs_epi32, _mm256_permute2f128_ps,
    _mm256_permute2x128_si256, _mm256_permute4x64_epi64, _mm256_permutevar8x32_epi32,
    _mm256_set1_epi16, _mm256_set1_epi32, _mm256_set1_epi8, _mm256_set1_ps, _mm256_set_m128i,
    _mm256_setr_epi32, _mm256_setr_epi8, _mm256_setr_ps, _mm256_setzero_ps, _mm256_setzero_si256,
    _mm256_shuffle_epi8, _mm256_shuffle_ps, _mm256_sign_epi8, _mm256_slli_epi32, _mm256_srli_epi16,
    _mm256_srlv_epi32, _mm256_storeu_ps, _mm256_storeu_si256, _mm256_sub_epi16, _mm256_sub_epi32,
    _mm256_sub_ps, _mm256_unpackhi_epi32, _mm256_unpackhi_epi64, _mm256_unpackhi_ps,
    _mm256_unpacklo_epi32, _mm256_unpacklo_epi64, _mm256_unpacklo_ps, _mm256_xor_si256,
    _mm_add_epi32, _mm_add_ps, _mm_add_ss, _mm_and_si128, _mm_castsi128_ps, _mm_cvtepi32_ps,
    _mm_cvtsi128_si32, _mm_cvtss_f32, _mm_loadu_si128, _mm_movehl_ps, _mm_mul_ps, _mm_or_si128,
    _mm_set1_epi32, _mm_set1_ps, _mm_setr_epi32, _mm_setr_ps, _mm_setzero_ps, _mm_setzero_si128,
    _mm_shuffle_epi32, _mm_shuffle_ps, _mm_slli_epi32, _mm_storeu_ps, _mm_storeu_si128, _CMP_ORD_Q,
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
        if n16 == cols {
            // No scalar tail: the four rows' sums through one `VPHADDD` tree, converted
            // together (integer sums are exact in any order).
            let mut v = [0.0f32; 4];
            // SAFETY: `v` holds 16 writable bytes.
            unsafe { _mm_storeu_ps(v.as_mut_ptr(), _mm_cvtepi32_ps(reduce4(acc))) };
            o.copy_from_slice(&v);
            continue;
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
/// columns), summed in the order of `lanes::dot_f32` (16 lanes in two `VFMADD`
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
/// Groups of 32 and multiples of 64 (both of the file's int4 formats) run tiles of eight
/// rows through the wide kernel ([`tiles_i4`]: 64 weights per load, the reductions of
/// eight rows shared); the rows left over, and other group sizes, the four-row kernel
/// below. Both give the same integer sums and f32 steps, so the same bits.
///
/// Four-row kernel: per block of 32 columns the inputs are split once, for four rows, into
/// even and odd columns (`VPSHUFB` + `VPERMQ`), and `8 (x_a + x_b)` per pair is taken once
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
    // SAFETY: AVX2; the rows and scales exist (checked above).
    unsafe { shaped_i4(q.as_ptr(), &shape, scales, x, y, None) };
    true
}

/// [`matvec_i4`] after its checks; `pre`: every tile's scales already transposed
/// ([`tile_scales`] of groups `0 .. groups` for tile `t` at `pre[t * groups ..]`), used by
/// the narrow kernel only.
///
/// # Safety
/// AVX2; `y.len()` rows of `s.row_bytes` bytes at `q` and `s.groups` scales each must
/// exist, `s.group` a positive multiple of 32.
#[target_feature(enable = "avx2")]
unsafe fn shaped_i4(
    q: *const u8,
    shape: &I4Shape,
    scales: Scales<'_>,
    x: &[i8],
    y: &mut [f32],
    pre: Option<&[[f32; TILE]]>,
) {
    let (rows, cols, group) = (y.len(), x.len(), shape.group);
    // Tiles of eight rows through the wide kernel where the groups fit its blocks of 64
    // columns; the other rows (and other group sizes) four and one at a time.
    let wide = group == I4_BLOCK || (group.is_multiple_of(64) && group <= I4_CHUNK);
    let tiled = if wide { rows / TILE * TILE } else { 0 };
    let (tiles, rest) = y.split_at_mut(tiled);
    if !tiles.is_empty() {
        // SAFETY: rows 0 .. tiled <= rows and their scales exist (the caller vouches).
        // Narrow inputs (the convs' windows, one call per position) get small stack
        // buffers: zeroing the wide ones would cost more than their products.
        unsafe {
            if cols <= I4_NARROW && group <= I4_NARROW {
                tiles_i4::<{ I4_NARROW / 64 }>(q, shape, scales, x, tiles, pre);
            } else {
                tiles_i4::<{ I4_CHUNK / 64 }>(q, shape, scales, x, tiles, None);
            }
        }
    }
    let quad_rows = rest.len() / ROWS * ROWS;
    let (quads, rest) = rest.split_at_mut(quad_rows);
    for (i, o) in quads.chunks_exact_mut(ROWS).enumerate() {
        // SAFETY: rows tiled + ROWS * i .. tiled + ROWS * (i + 1) <= rows and their scales
        // exist (the caller vouches).
        let d = unsafe { rows_i4::<ROWS>(q, tiled + ROWS * i, shape, scales, x) };
        o.copy_from_slice(&d);
    }
    let done = tiled + quad_rows;
    for (r, yo) in rest.iter_mut().enumerate() {
        // SAFETY: as above, for row done + r < rows.
        let [d] = unsafe { rows_i4::<1>(q, done + r, shape, scales, x) };
        *yo = d;
    }
}

/// Tiles of scales a conv layer's int4 kernel ([`conv_i4`]) keeps transposed on the stack
/// (eight f32 each, 8 KiB): 128 rows of 16 groups.
const CONV_SCALES: usize = 256;

/// An int4 convolution over the quantised padded input `x`: for every output position `j`
/// (`len_out` of them), `out[j rows .. (j + 1) rows]` gets what [`matvec_i4`] gives for the
/// window `x[j step .. j step + win]` (`rows = out.len() / len_out`, the weights' rows of
/// `win` columns). The same integer sums and f32 steps per position, so the same bits; but
/// the scales of every tile of eight rows are transposed once for the layer, not once per
/// position.
///
/// Returns `false` (nothing written) where the layout does not match (as [`matvec_i4`]),
/// `x` is too short, or the layer is not one the narrow tiled kernel runs: groups of 32 or
/// multiples of 64, windows of at most 512 columns, at most [`CONV_SCALES`] tiles of scales.
///
/// # Safety
/// The CPU must support AVX2.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2")]
pub unsafe fn conv_i4(
    q: &[u8],
    scales: Scales<'_>,
    group: usize,
    x: &[i8],
    win: usize,
    step: usize,
    len_out: usize,
    out: &mut [f32],
) -> bool {
    if len_out == 0 || !out.len().is_multiple_of(len_out) {
        return false;
    }
    let rows = out.len() / len_out;
    let Some(I4Layout { groups, row_bytes }) = i4_layout(q.len(), scales.len(), group, rows, win)
    else {
        return false;
    };
    let need = (len_out - 1)
        .checked_mul(step)
        .and_then(|v| v.checked_add(win));
    let wide = group == I4_BLOCK || (group.is_multiple_of(64) && group <= I4_NARROW);
    let tiles = rows / TILE;
    if !wide || win > I4_NARROW || tiles * groups > CONV_SCALES || need.is_none_or(|n| n > x.len())
    {
        return false;
    }
    let shape = I4Shape {
        row_bytes,
        groups,
        group,
    };
    let mut table = Align32([[0.0f32; TILE]; CONV_SCALES]);
    let table = table.0.get_mut(..tiles * groups).unwrap_or(&mut []);
    for (t, st) in table.chunks_exact_mut(groups.max(1)).enumerate() {
        tile_scales(scales, t * TILE, groups, 0, groups, st);
    }
    for (j, y) in out.chunks_exact_mut(rows.max(1)).enumerate() {
        let Some(xw) = x.get(j * step..j * step + win) else {
            return false;
        };
        // SAFETY: AVX2; the rows and scales exist (`i4_layout` above); the table holds
        // every tile's groups.
        unsafe { shaped_i4(q.as_ptr(), &shape, scales, xw, y, Some(table)) };
    }
    true
}

/// Conv windows of at most this many columns (`conv0`'s 5) take the narrow kernels
/// ([`conv_i8_narrow`], [`conv_i4_narrow`]).
pub const NARROW_WIN: usize = 16;
/// Vectors of eight rows' weights (one column each) those kernels keep on the stack
/// (8 KiB): 256 rows of windows of 8, 128 of 16.
const NARROW_W: usize = 256;
/// Tiles of eight rows whose scales [`conv_i4_narrow`] keeps (256 rows).
const NARROW_TILES: usize = 32;

/// An int8 convolution with narrow windows (`win <= NARROW_WIN` columns): `out[j rows + r]
/// = (w_r . x[j step .. j step + win]) as f32` for every position `j < len_out` (`rows =
/// out.len() / len_out`, a multiple of 8; `w` row-major `[rows, win]`), what
/// [`matvec_i8`] gives per position. The weights are widened to i32 once per layer, eight
/// rows in lanes per column; per position and tile of eight rows one `VPMULLD` + `VPADDD`
/// per column (the window's inputs broadcast), instead of a call per position with
/// scalar rows. Integer sums are exact, so the same bits.
///
/// Returns `false` (nothing written) where it does not apply: a wider window, rows not a
/// multiple of 8, too many weights for its table, `w` or `x` too short.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub unsafe fn conv_i8_narrow(
    w: &[i8],
    x: &[i8],
    win: usize,
    step: usize,
    len_out: usize,
    out: &mut [f32],
) -> bool {
    let Some(tiles) = narrow_tiles(x, win, step, len_out, out) else {
        return false;
    };
    if w.len() < tiles * TILE * win {
        return false;
    }
    let mut wt = [_mm256_setzero_si256(); NARROW_W];
    for (t, wk) in wt.chunks_exact_mut(win).take(tiles).enumerate() {
        for (k, v) in wk.iter_mut().enumerate() {
            let at = |l: usize| w.get((t * TILE + l) * win + k).copied().unwrap_or(0) as i32;
            *v = _mm256_setr_epi32(at(0), at(1), at(2), at(3), at(4), at(5), at(6), at(7));
        }
    }
    narrow_dots(wt.get(..tiles * win).unwrap_or(&[]), win, x, step, out, &[]);
    true
}

/// The int4 counterpart of [`conv_i8_narrow`] (`q`, `scales`, `group` as for
/// [`matvec_i4`]): the nibbles decoded to i32 once per layer, the window inside one group,
/// and per tile `0 + dot as f32 * scale` in f32, exactly what [`matvec_i4`] computes for a
/// one-group row. `false` (nothing written) where the layout does not match or the kernel
/// does not apply.
///
/// # Safety
/// The CPU must support AVX2.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2")]
pub unsafe fn conv_i4_narrow(
    q: &[u8],
    scales: Scales<'_>,
    group: usize,
    x: &[i8],
    win: usize,
    step: usize,
    len_out: usize,
    out: &mut [f32],
) -> bool {
    let Some(tiles) = narrow_tiles(x, win, step, len_out, out) else {
        return false;
    };
    let rows = tiles * TILE;
    let Some(I4Layout { groups, row_bytes }) = i4_layout(q.len(), scales.len(), group, rows, win)
    else {
        return false;
    };
    if groups != 1 || tiles > NARROW_TILES {
        return false;
    }
    let nib = |r: usize, k: usize| {
        let b = q.get(r * row_bytes + k / 2).copied().unwrap_or(0);
        let v = if k.is_multiple_of(2) { b << 4 } else { b };
        ((v as i8) >> 4) as i32
    };
    let mut wt = [_mm256_setzero_si256(); NARROW_W];
    let mut st = [_mm256_setzero_ps(); NARROW_TILES];
    for (t, (wk, sc)) in wt
        .chunks_exact_mut(win)
        .zip(st.iter_mut())
        .take(tiles)
        .enumerate()
    {
        let r0 = t * TILE;
        for (k, v) in wk.iter_mut().enumerate() {
            let at = |l: usize| nib(r0 + l, k);
            *v = _mm256_setr_epi32(at(0), at(1), at(2), at(3), at(4), at(5), at(6), at(7));
        }
        let s = |l: usize| scales.get(r0 + l);
        *sc = _mm256_setr_ps(s(0), s(1), s(2), s(3), s(4), s(5), s(6), s(7));
    }
    let wt = wt.get(..tiles * win).unwrap_or(&[]);
    narrow_dots(wt, win, x, step, out, st.get(..tiles).unwrap_or(&[]));
    true
}

/// The tiles of eight rows of a narrow conv, if the narrow kernels take it: `win` in
/// `1 ..= NARROW_WIN`, `out` a whole number of positions of a whole number of tiles, at
/// most `NARROW_W` weight vectors, `x` long enough for every window.
fn narrow_tiles(x: &[i8], win: usize, step: usize, len_out: usize, out: &[f32]) -> Option<usize> {
    if win == 0 || win > NARROW_WIN || len_out == 0 || !out.len().is_multiple_of(len_out) {
        return None;
    }
    let rows = out.len() / len_out;
    let need = (len_out - 1).checked_mul(step)?.checked_add(win)?;
    let ok = rows > 0 && rows.is_multiple_of(TILE) && rows / TILE * win <= NARROW_W;
    (ok && need <= x.len()).then_some(rows / TILE)
}

/// The narrow kernels' loop: `wt[t win + k]` the weights of column `k` for the rows of
/// tile `t` (lanes); per position the window's inputs broadcast, per tile the exact i32 dot,
/// converted; with `post` (one vector per tile), `0 + dot * post[t]`.
#[inline]
#[target_feature(enable = "avx2")]
fn narrow_dots(
    wt: &[__m256i],
    win: usize,
    x: &[i8],
    step: usize,
    out: &mut [f32],
    post: &[__m256],
) {
    let tiles = wt.len() / win.max(1);
    let mut xv = [_mm256_setzero_si256(); NARROW_WIN];
    for (j, y) in out.chunks_exact_mut((tiles * TILE).max(1)).enumerate() {
        let Some(xw) = x.get(j * step..j * step + win) else {
            return;
        };
        for (v, &xi) in xv.iter_mut().zip(xw) {
            *v = _mm256_set1_epi32(xi as i32);
        }
        for (t, (yt, wk)) in y
            .chunks_exact_mut(TILE)
            .zip(wt.chunks_exact(win))
            .enumerate()
        {
            let mut acc = _mm256_setzero_si256();
            for (w, xk) in wk.iter().zip(&xv) {
                acc = _mm256_add_epi32(acc, _mm256_mullo_epi32(*w, *xk));
            }
            let mut d = _mm256_cvtepi32_ps(acc);
            if let Some(sc) = post.get(t) {
                d = _mm256_add_ps(_mm256_setzero_ps(), _mm256_mul_ps(d, *sc));
            }
            // SAFETY: `yt` holds TILE = 8 f32.
            unsafe { _mm256_storeu_ps(yt.as_mut_ptr(), d) };
        }
    }
}

/// ELU in place: [`crate::activation::elu`] on eight lanes at a time with the same f32
/// operations in the same order (no FMA), so the same bits; the last `len % 8` values
/// through the scalar function.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub unsafe fn elu_inplace(xs: &mut [f32]) {
    let mut chunks = xs.chunks_exact_mut(8);
    for c in &mut chunks {
        // SAFETY: `c` holds 8 f32.
        unsafe {
            let x = _mm256_loadu_ps(c.as_ptr());
            _mm256_storeu_ps(c.as_mut_ptr(), elu8(x));
        }
    }
    crate::activation::elu_slice(chunks.into_remainder());
}

/// Eight lanes of `activation::elu`, i.e. `max(expm1_nonpos(min(x, 0)), x)`.
///
/// `MINPS` / `MAXPS` return their second operand when either is NaN (or both are zero):
/// `min(x, 0)` is 0 for a NaN `x` and `max(x, e)` is `e`, as the scalar `min` / `max`
/// give (the zero signs agree too: test `tests::elu_equals_scalar`).
#[inline]
#[target_feature(enable = "avx2")]
fn elu8(x: __m256) -> __m256 {
    use crate::activation::expm1_consts::{
        C2, C3, C4, C5, C6, C7, LN2_HI, LN2_LO, LOG2E, LOW, ROUND,
    };
    let zero = _mm256_setzero_ps();
    let set = _mm256_set1_ps;
    let m = _mm256_min_ps(x, zero);
    let m = _mm256_min_ps(_mm256_max_ps(m, set(LOW)), zero);
    let round = set(ROUND);
    let t = _mm256_add_ps(_mm256_mul_ps(m, set(LOG2E)), round);
    let nf = _mm256_sub_ps(t, round);
    let r = _mm256_sub_ps(
        _mm256_sub_ps(m, _mm256_mul_ps(nf, set(LN2_HI))),
        _mm256_mul_ps(nf, set(LN2_LO)),
    );
    let horner = |a: f32, c: __m256| _mm256_add_ps(set(a), _mm256_mul_ps(r, c));
    let c = horner(C6, set(C7));
    let c = horner(C5, c);
    let c = horner(C4, c);
    let c = horner(C3, c);
    let c = horner(C2, c);
    let p = _mm256_add_ps(r, _mm256_mul_ps(_mm256_mul_ps(r, r), c));
    let n = _mm256_sub_epi32(
        _mm256_castps_si256(t),
        _mm256_set1_epi32(ROUND.to_bits() as i32),
    );
    let s = _mm256_castsi256_ps(_mm256_slli_epi32::<23>(_mm256_add_epi32(
        n,
        _mm256_set1_epi32(127),
    )));
    let e = _mm256_add_ps(_mm256_mul_ps(s, p), _mm256_sub_ps(s, set(1.0)));
    _mm256_max_ps(x, e)
}

/// `quant::quantize` (one scale for the vector, `max |x| / 127`) in AVX2: the maximum in
/// four vectors of eight lanes (exact in any order; NaN skipped as there), then per 32
/// values the reference's `x * inv`, `+ copysign(0.5, x * inv)`, NaN to 0, clamp to
/// `[-128, 127]` and truncation, packed to bytes; the last `len % 32` values through the
/// scalar rounding. Bit-identical to the reference (test `tests::quantize_equals_reference`).
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub unsafe fn quantize(x: &[f32], q: &mut [i8]) -> f32 {
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    let mut m = [_mm256_setzero_ps(); 4];
    let mut xc = x.chunks_exact(32);
    for c in &mut xc {
        for (k, mk) in m.iter_mut().enumerate() {
            // SAFETY: `c` holds 32 f32.
            let v = unsafe { _mm256_loadu_ps(c.as_ptr().add(8 * k)) };
            // A NaN `|v|` leaves the maximum as it was (`MAXPS` returns its second operand).
            *mk = _mm256_max_ps(_mm256_and_ps(v, abs), *mk);
        }
    }
    let mut lanes = [0.0f32; 32];
    for (k, mk) in m.iter().enumerate() {
        // SAFETY: `lanes` holds 32 f32.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr().add(8 * k), *mk) };
    }
    let amax = lanes
        .iter()
        .chain(xc.remainder())
        .fold(0.0f32, |a, v| a.max(v.abs()));
    let (scale, inv) = crate::quant::scale_of(amax);
    let n = x.len().min(q.len());
    let (Some(x), Some(q)) = (x.get(..n), q.get_mut(..n)) else {
        return scale;
    };
    let inv8 = _mm256_set1_ps(inv);
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let mut xc = x.chunks_exact(32);
    let mut qc = q.chunks_exact_mut(32);
    for (xk, qk) in (&mut xc).zip(&mut qc) {
        // SAFETY: `xk` holds 32 f32.
        let v: [__m256i; 4] = core::array::from_fn(|k| {
            round8(unsafe { _mm256_loadu_ps(xk.as_ptr().add(8 * k)) }, inv8)
        });
        // i32 -> i16 -> i8 (no saturation: the values are in [-128, 127]); the packs work
        // per 128-bit half, so four bytes of each input vector end up in each half.
        let b = _mm256_packs_epi16(
            _mm256_packs_epi32(v[0], v[1]),
            _mm256_packs_epi32(v[2], v[3]),
        );
        let b = _mm256_permutevar8x32_epi32(b, order);
        // SAFETY: `qk` holds 32 bytes.
        unsafe { _mm256_storeu_si256(qk.as_mut_ptr().cast(), b) };
    }
    for (qi, &xi) in qc.into_remainder().iter_mut().zip(xc.remainder()) {
        *qi = crate::quant::round_q(xi * inv);
    }
    scale
}

/// Eight lanes of `quant::round_q(x * inv)` as i32 in `[-128, 127]`: clamping before the
/// truncation gives what truncating (saturating) and clamping after gives.
#[inline]
#[target_feature(enable = "avx2")]
fn round8(x: __m256, inv: __m256) -> __m256i {
    let v = _mm256_mul_ps(x, inv);
    let sign = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MIN));
    let half = _mm256_or_ps(_mm256_and_ps(v, sign), _mm256_set1_ps(0.5));
    let w = _mm256_add_ps(v, half);
    // NaN to +0 (`as i32` maps NaN to 0).
    let w = _mm256_and_ps(w, _mm256_cmp_ps::<_CMP_ORD_Q>(w, w));
    let w = _mm256_min_ps(
        _mm256_max_ps(w, _mm256_set1_ps(-128.0)),
        _mm256_set1_ps(127.0),
    );
    _mm256_cvttps_epi32(w)
}

/// Columns of the smallest int4 group (one block of 16 weight bytes).
const I4_BLOCK: usize = 32;
/// Rows of one tile of the wide int4 kernel ([`tiles_i4`]).
const TILE: usize = 8;
/// Columns whose inputs [`tiles_i4`] splits into even and odd ones at a time (on the stack).
const I4_CHUNK: usize = 12288;
/// The same for inputs of at most this many columns.
const I4_NARROW: usize = 512;

/// The wide int4 kernel: `y[r]` for every row of `y` (a whole number of tiles of eight
/// rows), groups of 32 or a multiple of 64 no wider than `64 NB`.
///
/// Per chunk of up to `64 NB` columns the inputs are split once for all rows into even
/// and odd columns (`VPSHUFB` + `VPERMQ`, into 32-byte aligned stack buffers) and
/// `8 sum(x)` is taken per group. Per tile of eight rows and block of 64 columns, each row
/// takes one 32-byte load of 64 weights: `VPXOR 0x88` (each nibble `q` read as `q + 8` in
/// `[0, 15]`), `VPAND 0x0F` the low nibbles (even columns), `VPSRLW 4` + `VPAND` the high
/// ones (odd columns), two `VPMADDUBSW` with the even and odd inputs (pairs of at most
/// 2 * 15 * 128, never saturating) and one `VPADDW`: 7 instructions per 64 MACs. A
/// `VPMADDWD` + `VPUNPCK*` tree ([`tree16`]) turns the tile's eight rows into one vector
/// per group (one lane per row; groups of 32 are the two 128-bit halves of a block),
/// `8 sum(x)` comes off it (the excess of `q + 8`), and each lane does the reference's
/// `y += sum as f32 * scale` in group order, with the scales of every eight groups
/// transposed to rows in lanes ([`tile_scales`]), or taken from `pre` where the caller
/// transposed them already (tile `t`, group `g` at `pre[t * groups + g]`: [`conv_i4`]).
///
/// # Safety
/// AVX2; `y.len()` (a multiple of [`TILE`]) rows of `s.row_bytes` bytes at `q` and
/// `s.groups` scales each must exist, and `s.group` must be 32 or a multiple of 64 no
/// wider than `64 NB`.
#[target_feature(enable = "avx2")]
unsafe fn tiles_i4<const NB: usize>(
    q: *const u8,
    s: &I4Shape,
    scales: Scales<'_>,
    x: &[i8],
    y: &mut [f32],
    pre: Option<&[[f32; TILE]]>,
) {
    let cols = x.len();
    let group = s.group;
    let pairs = group == I4_BLOCK;
    let chunk = 64 * NB / group.max(1) * group;
    if chunk == 0 {
        return;
    }
    // Blocks of 64 columns: 32 even and 32 odd inputs, two groups of 32 (`8 sum(x)` and
    // the tile's scales).
    // 32-byte aligned, so that no 32-byte load of them splits a cache line or waits on
    // two stores.
    let mut xe = Align32([[0i8; 32]; NB]);
    let mut xo = Align32([[0i8; 32]; NB]);
    let mut xsum = [[0i32; 2]; NB];
    // The tile's scales of eight groups, rows in lanes.
    let mut st = Align32([[0.0f32; TILE]; 8]);
    let (xe, xo) = (xe.0.as_flattened_mut(), xo.0.as_flattened_mut());
    let xsum = xsum.as_flattened_mut();
    let st = &mut st.0;
    y.fill(0.0);
    let mut c0 = 0;
    while c0 < cols {
        let n = chunk.min(cols - c0);
        let xc = x.get(c0..c0 + n).unwrap_or(&[]);
        let ng = n.div_ceil(group);
        let g0 = c0 / group;
        // Columns the blocks read: whole blocks of 64 (groups of 32), whole groups else.
        let span = if pairs {
            n.div_ceil(64) * 64
        } else {
            ng * group
        };
        split_even_odd(xc, span, group, xe, xo, xsum);
        for (t, yt) in y.chunks_exact_mut(TILE).enumerate() {
            let first = t * TILE;
            let base = q.wrapping_add(first * s.row_bytes + c0 / 2);
            // SAFETY: `yt` holds TILE = 8 f32.
            let mut tot = unsafe { _mm256_loadu_ps(yt.as_ptr()) };
            let mut add = |gi: usize, v: __m256i| {
                let sc = match pre {
                    Some(p) => p.get(t * s.groups + g0 + gi),
                    None => {
                        // Groups come in order: every eighth, the scales of the next eight.
                        if gi.is_multiple_of(8) {
                            let n8 = ng.saturating_sub(gi).min(8);
                            tile_scales(scales, first, s.groups, g0 + gi, n8, st);
                        }
                        st.get(gi % 8)
                    }
                };
                let (Some(&xs), Some(sc)) = (xsum.get(gi), sc) else {
                    return;
                };
                let v = _mm256_sub_epi32(v, _mm256_set1_epi32(xs));
                // SAFETY: `sc` holds 8 f32.
                let sc = unsafe { _mm256_loadu_ps(sc.as_ptr()) };
                tot = _mm256_add_ps(tot, _mm256_mul_ps(_mm256_cvtepi32_ps(v), sc));
            };
            // Blocks of 64 columns: groups of 32 take the low and the high 128 bits of a
            // block (groups 2b and 2b + 1), larger ones whole blocks.
            let per = group / 64;
            let nb = if pairs { ng.div_ceil(2) } else { ng * per };
            let (mut lo, mut hi) = (_mm256_setzero_si256(), _mm256_setzero_si256());
            let (mut left, mut gi) = (per, 0);
            for b in 0..nb {
                let full = !pairs || 2 * b + 1 < ng;
                // SAFETY: bytes 32 b .. 32 b + 32 of `xe` / `xo` exist (64 b < span <=
                // 64 NB); each row's weights of this block (its first 16 bytes unless
                // `full`) lie inside its row_bytes.
                let d = unsafe {
                    let e = _mm256_loadu_si256(xe.as_ptr().add(32 * b).cast());
                    let o = _mm256_loadu_si256(xo.as_ptr().add(32 * b).cast());
                    let p = base.add(32 * b);
                    let mut d = [_mm256_setzero_si256(); TILE];
                    for (r, dr) in d.iter_mut().enumerate() {
                        *dr = block64(p.add(r * s.row_bytes), full, e, o);
                    }
                    d
                };
                let (l, h) = tree16(d);
                if pairs {
                    add(2 * b, _mm256_permute2x128_si256::<0x20>(l, h));
                    if full {
                        add(2 * b + 1, _mm256_permute2x128_si256::<0x31>(l, h));
                    }
                } else {
                    lo = _mm256_add_epi32(lo, l);
                    hi = _mm256_add_epi32(hi, h);
                    left -= 1;
                    if left == 0 {
                        let v = _mm256_add_epi32(
                            _mm256_permute2x128_si256::<0x20>(lo, hi),
                            _mm256_permute2x128_si256::<0x31>(lo, hi),
                        );
                        add(gi, v);
                        (lo, hi) = (_mm256_setzero_si256(), _mm256_setzero_si256());
                        (left, gi) = (per, gi + 1);
                    }
                }
            }
            // SAFETY: `yt` holds TILE = 8 f32.
            unsafe { _mm256_storeu_ps(yt.as_mut_ptr(), tot) };
        }
        c0 += n;
    }
}

/// A 32-byte aligned stack buffer.
#[repr(C, align(32))]
pub(crate) struct Align32<T>(pub(crate) T);

/// One row's 64 int4 weights at `p` (32 bytes; only the first 16, the upper half read as
/// zero, unless `full`) times the even (`e`) and odd (`o`) inputs: sixteen i16 lanes,
/// lanes 0 to 7 the first 32 columns, 8 to 15 the next 32, each the sum of four `(q + 8) x`
/// (in `[-7680, 7620]`).
///
/// # Safety
/// AVX2; 32 (or, without `full`, 16) readable bytes at `p`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn block64(p: *const u8, full: bool, e: __m256i, o: __m256i) -> __m256i {
    // SAFETY: the caller vouches for the bytes.
    let w = unsafe {
        if full {
            _mm256_loadu_si256(p.cast())
        } else {
            _mm256_set_m128i(_mm_setzero_si128(), _mm_loadu_si128(p.cast()))
        }
    };
    let w = _mm256_xor_si256(w, _mm256_set1_epi8(0x88u8 as i8));
    let m = _mm256_set1_epi8(0x0F);
    let lo = _mm256_and_si256(w, m);
    let hi = _mm256_and_si256(_mm256_srli_epi16::<4>(w), m);
    _mm256_add_epi16(_mm256_maddubs_epi16(lo, e), _mm256_maddubs_epi16(hi, o))
}

/// Eight rows' [`block64`] lanes to `(rows 0-3, rows 4-7)` in i32: in each result, lane
/// `r` (of the low 128 bits) is the sum of lanes 0 to 7 of row `r`, lane `4 + r` that of
/// lanes 8 to 15. `VPMADDWD` by ones, then two levels of `VPUNPCK*` + `VPADDD` (AMD's
/// `VPHADDD` / `VPHADDW` are three micro-ops on the port the multiplies need).
#[inline]
#[target_feature(enable = "avx2")]
fn tree16(p: [__m256i; TILE]) -> (__m256i, __m256i) {
    let ones = _mm256_set1_epi16(1);
    let [a0, a1, a2, a3, a4, a5, a6, a7] = p.map(|v| _mm256_madd_epi16(v, ones));
    // Per 128-bit half: (row a, row b) partial sums, two each.
    let pair = |a: __m256i, b: __m256i| {
        _mm256_add_epi32(_mm256_unpacklo_epi32(a, b), _mm256_unpackhi_epi32(a, b))
    };
    let quad = |t0: __m256i, t1: __m256i| {
        _mm256_add_epi32(_mm256_unpacklo_epi64(t0, t1), _mm256_unpackhi_epi64(t0, t1))
    };
    (
        quad(pair(a0, a1), pair(a2, a3)),
        quad(pair(a4, a5), pair(a6, a7)),
    )
}

/// Splits `x` into its even (`xe`) and odd (`xo`) columns, zero from `x.len()` up to
/// `span` columns (`span / 2` bytes of each written; `span` a multiple of 32 no larger than
/// twice their length), and writes `8 sum(x)` per group of `group` columns (a multiple of
/// 32) into `xsum` (zero past the end of `x`).
#[inline]
#[target_feature(enable = "avx2")]
fn split_even_odd(
    x: &[i8],
    span: usize,
    group: usize,
    xe: &mut [i8],
    xo: &mut [i8],
    xsum: &mut [i32],
) {
    // In each 128-bit lane: even bytes, then odd bytes.
    let split = _mm256_setr_epi8(
        0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5, 7, 9, 11, 13, 15, 0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5,
        7, 9, 11, 13, 15,
    );
    let ones8 = _mm256_set1_epi8(1);
    let ones16 = _mm256_set1_epi16(1);
    let n = span.min(2 * xe.len()).min(2 * xo.len()) / 32 * 32;
    let per = (group / 32).max(1);
    xsum.fill(0);
    let mut pad = [0i8; 32];
    for k in (0..n).step_by(32) {
        let src = match x.get(k..k + 32) {
            Some(v) => v,
            None => {
                pad.fill(0);
                for (p, &v) in pad.iter_mut().zip(x.get(k..).unwrap_or(&[])) {
                    *p = v;
                }
                &pad[..]
            }
        };
        let (Some(de), Some(dst_o)) =
            (xe.get_mut(k / 2..k / 2 + 16), xo.get_mut(k / 2..k / 2 + 16))
        else {
            return;
        };
        // SAFETY: `src` holds 32 bytes, `de` and `dst_o` 16 each.
        let v = unsafe { _mm256_loadu_si256(src.as_ptr().cast()) };
        let eo = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_shuffle_epi8(v, split));
        // SAFETY: as above.
        unsafe {
            _mm_storeu_si128(de.as_mut_ptr().cast(), _mm256_castsi256_si128(eo));
            _mm_storeu_si128(dst_o.as_mut_ptr().cast(), _mm256_extracti128_si256::<1>(eo));
        }
        // Pairs of at most 2 * 128 in 16 bits, then i32 lanes.
        let sum = hsum(_mm256_madd_epi16(_mm256_maddubs_epi16(ones8, v), ones16));
        if let Some(xs) = xsum.get_mut(k / 32 / per) {
            *xs += 8 * sum;
        }
    }
}

/// The scales of rows `first .. first + 8` for groups `g0 .. g0 + ng` (`groups` per row)
/// into `st[g - g0][r - first]`: eight groups at a time by an 8 x 8 transpose (reading up
/// to seven scales past the chunk's, which are not used), f16 through the bit operations
/// and exact multiply of `half::f16_to_f32`; where the slice ends before the last of those
/// reads, every scale through `Scales::get`.
#[inline]
#[target_feature(enable = "avx2")]
fn tile_scales(
    s: Scales<'_>,
    first: usize,
    groups: usize,
    g0: usize,
    ng: usize,
    st: &mut [[f32; TILE]],
) {
    let at = |r: usize, g: usize| (first + r) * groups + g0 + g;
    // One past the last scale the 8-wide loads read.
    let end = at(TILE - 1, ng.div_ceil(8) * 8);
    let Some(st) = st.get_mut(..ng) else {
        return;
    };
    if end > s.len() {
        for (k, d) in st.iter_mut().enumerate() {
            for (r, dv) in d.iter_mut().enumerate() {
                *dv = s.get(at(r, k));
            }
        }
        return;
    }
    for (g, dst) in (0..ng).step_by(8).zip(st.chunks_mut(8)) {
        // SAFETY: every load reads scales at(r, g) .. at(r, g) + 8 <= end <= s.len().
        let v: [__m256; TILE] = match s {
            Scales::F32(a) => {
                core::array::from_fn(|r| unsafe { _mm256_loadu_ps(a.as_ptr().add(at(r, g))) })
            }
            Scales::F16(a) => core::array::from_fn(|r| {
                // SAFETY: as above (8 u16 = 16 bytes).
                let h = unsafe { _mm_loadu_si128(a.as_ptr().add(at(r, g)).cast()) };
                f16x8(_mm256_cvtepu16_epi32(h))
            }),
        };
        for (d, col) in dst.iter_mut().zip(transpose8(v)) {
            // SAFETY: `d` holds 8 f32.
            unsafe { _mm256_storeu_ps(d.as_mut_ptr(), col) };
        }
    }
}

/// Eight f16 bit patterns (one per i32 lane) as f32, exactly as `half::f16_to_f32`.
#[inline]
#[target_feature(enable = "avx2")]
fn f16x8(h: __m256i) -> __m256 {
    let sign = _mm256_slli_epi32::<16>(_mm256_and_si256(h, _mm256_set1_epi32(0x8000)));
    let rest = _mm256_slli_epi32::<13>(_mm256_and_si256(h, _mm256_set1_epi32(0x7fff)));
    // 2^112, exactly.
    let scale = _mm256_set1_ps(f32::from_bits((127 + 112) << 23));
    _mm256_mul_ps(_mm256_castsi256_ps(_mm256_or_si256(sign, rest)), scale)
}

/// 8 x 8 transpose: lane `r` of result `g` is lane `g` of input `r`.
#[inline]
#[target_feature(enable = "avx2")]
fn transpose8([r0, r1, r2, r3, r4, r5, r6, r7]: [__m256; 8]) -> [__m256; 8] {
    let t0 = _mm256_unpacklo_ps(r0, r1);
    let t1 = _mm256_unpackhi_ps(r0, r1);
    let t2 = _mm256_unpacklo_ps(r2, r3);
    let t3 = _mm256_unpackhi_ps(r2, r3);
    let t4 = _mm256_unpacklo_ps(r4, r5);
    let t5 = _mm256_unpackhi_ps(r4, r5);
    let t6 = _mm256_unpacklo_ps(r6, r7);
    let t7 = _mm256_unpackhi_ps(r6, r7);
    let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    [
        _mm256_permute2f128_ps::<0x20>(u0, u4),
        _mm256_permute2f128_ps::<0x20>(u1, u5),
        _mm256_permute2f128_ps::<0x20>(u2, u6),
        _mm256_permute2f128_ps::<0x20>(u3, u7),
        _mm256_permute2f128_ps::<0x31>(u0, u4),
        _mm256_permute2f128_ps::<0x31>(u1, u5),
        _mm256_permute2f128_ps::<0x31>(u2, u6),
        _mm256_permute2f128_ps::<0x31>(u3, u7),
    ]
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
pub(crate) fn hsum(a: __m256i) -> i32 {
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
        let mut next = crate::lcg::lcg(41u32);
        let mut r = || {
            let s = next();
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

    /// The wide kernel's chunks of `I4_CHUNK` columns (whole, ragged, a last group alone
    /// in its block of 64), tiles of eight rows with four and one left over, blocks of
    /// eight groups of scales with a ragged rest, and a group size it leaves to the
    /// four-row kernel (96).
    #[test]
    fn int4_wide_equals_plain() {
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        let c = super::I4_CHUNK;
        let shapes = [
            (8, c, 32),
            (13, c + 32, 32),
            (16, 2 * c + 70, 32),
            (8, c + 5, 64),
            (24, 2 * c + 130, 64),
            (9, c + 64, 128),
            (8, 3 * c / 2 + 40, 256),
            (15, 600, 96),
            (8, 520, 32),
            (8, 17, 64),
            // The narrow buffers (at most I4_NARROW columns) with every group size.
            (16, super::I4_NARROW, 32),
            (8, super::I4_NARROW - 30, 64),
            (9, super::I4_NARROW, 128),
            (8, super::I4_NARROW, super::I4_NARROW),
        ];
        // SAFETY: AVX2 checked above.
        crate::kernels::check_matvec_i4_shapes(
            &|q, s, g, x, y| unsafe { super::matvec_i4(q, s, g, x, y) },
            &shapes,
        );
    }

    /// `elu_inplace` gives `activation::elu`'s bits for every value: NaN, infinities, both
    /// zeros, subnormals, the clamp at -17.5 and values all over, in slices with and
    /// without a ragged tail.
    #[test]
    fn elu_equals_scalar() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut s = 5u32;
        let mut xs: Vec<f32> = vec![
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            -17.5,
            -17.500002,
            -17.499998,
            -0.346_573_6,
            f32::MAX,
            f32::MIN,
        ];
        for _ in 0..20_000 {
            s = crate::lcg::step(s);
            // Random bit patterns (every exponent), and uniform values in [-30, 10).
            xs.push(f32::from_bits(s));
            xs.push((s >> 8) as f32 / (1u32 << 24) as f32 * 40.0 - 30.0);
        }
        // Every 4099th f32 below zero.
        let mut bits = 0x8000_0000u32;
        while bits < 0xff80_0000 {
            xs.push(f32::from_bits(bits));
            bits += 4099;
        }
        for len in [xs.len(), 7, 8, 9, 0] {
            let mut got = xs[..len].to_vec();
            // SAFETY: AVX2 checked above.
            unsafe { super::elu_inplace(&mut got) };
            for (x, g) in xs.iter().zip(&got) {
                let want = crate::activation::elu(*x);
                assert_eq!(
                    g.to_bits(),
                    want.to_bits(),
                    "elu({x:e}, {:#x})",
                    x.to_bits()
                );
            }
        }
    }

    /// `quantize` gives `quant::quantize`'s bytes and scale: random vectors of every
    /// length class (under, at and over 32), values at the rounding ties, NaN and
    /// infinities among them, a maximum so small that `127 / max` overflows, all zeros,
    /// and an output shorter than the input.
    #[test]
    fn quantize_equals_reference() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut next = crate::lcg::lcg(77u32);
        let mut r = || {
            let s = next();
            (s >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0
        };
        let mut cases: Vec<Vec<f32>> = Vec::new();
        for n in [0usize, 1, 5, 31, 32, 33, 64, 100, 365, 5888, 11_520] {
            cases.push((0..n).map(|_| r() * 3.0).collect());
        }
        // Exact ties: max 127, so inv is 1 and x + 0.5 lands on .5 boundaries.
        cases.push(
            (0..200)
                .map(|i| i as f32 * 0.5 - 50.0)
                .chain([127.0])
                .collect(),
        );
        // Just below and above the ties, and values rounding up into the next integer.
        cases.push(
            (0..300)
                .map(|i| {
                    let v = (i as f32 - 150.0) * 0.5;
                    [v.next_down(), v, v.next_up()][i % 3]
                })
                .chain([-127.0, 0.49999997, -0.49999997])
                .collect(),
        );
        let mut specials: Vec<f32> = (0..70).map(|_| r()).collect();
        for (i, v) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, -f32::NAN]
            .into_iter()
            .enumerate()
        {
            specials[7 + 13 * i] = v;
        }
        cases.push(specials.clone());
        // NaN only where the maximum is finite.
        specials.retain(|v| !v.is_infinite());
        cases.push(specials);
        // A subnormal maximum: 127 / max is infinite, products are NaN or infinite.
        cases.push(
            (0..40)
                .map(|i| f32::from_bits(i % 3) * if i % 2 == 0 { 1.0 } else { -1.0 })
                .collect(),
        );
        cases.push(vec![0.0; 45]);
        cases.push(vec![-0.0; 33]);
        for x in &cases {
            for qlen in [x.len(), x.len().saturating_sub(3), x.len() / 2] {
                let mut want = vec![99i8; qlen];
                let mut got = vec![99i8; qlen];
                let sw = crate::quant::quantize(x, &mut want);
                // SAFETY: AVX2 checked above.
                let sg = unsafe { super::quantize(x, &mut got) };
                assert_eq!(sg.to_bits(), sw.to_bits(), "scale, {} values", x.len());
                assert_eq!(got, want, "{} values, {qlen} out", x.len());
            }
        }
    }

    /// `conv_i4` gives `matvec_i4`'s bits at every position: the paper's three convs with
    /// groups of 32 (f32 scales) and 64 (f16), rows in whole tiles and with four and
    /// three left over, windows that do not fill a group; and it refuses what it cannot
    /// run (nothing written).
    #[test]
    fn conv_i4_equals_matvec_per_position() {
        use crate::scales::Scales;
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        let mut next = crate::lcg::lcg(43u32);
        let mut r = || {
            let s = next();
            s >> 8
        };
        for (rows, c_in, k, stride, len_out) in [
            (32usize, 1usize, 5usize, 2usize, 180usize),
            (64, 32, 5, 2, 90),
            (128, 64, 3, 1, 90),
            (20, 3, 3, 1, 11),
            (11, 6, 5, 2, 4),
            (8, 48, 3, 2, 7),
        ] {
            let win = k * c_in;
            let step = stride * c_in;
            for group in [32usize, 64] {
                let groups = win.div_ceil(group);
                let q: Vec<u8> = (0..rows * groups * group / 2).map(|_| r() as u8).collect();
                let s32: Vec<f32> = (0..rows * groups)
                    .map(|_| (r() % 1000) as f32 * 1e-5 + 1e-4)
                    .collect();
                let s16: Vec<u16> = s32.iter().map(|&v| crate::half::f32_to_f16(v)).collect();
                let x: Vec<i8> = (0..(len_out - 1) * step + win)
                    .map(|_| (r() % 255) as i32 as i8)
                    .collect();
                let sc = if group == 32 {
                    Scales::F32(&s32)
                } else {
                    Scales::F16(&s16)
                };
                let mut want = vec![0.0f32; len_out * rows];
                for (j, y) in want.chunks_exact_mut(rows).enumerate() {
                    // SAFETY: AVX2 checked above.
                    assert!(unsafe {
                        super::matvec_i4(&q, sc, group, &x[j * step..j * step + win], y)
                    });
                }
                let mut got = vec![f32::NAN; len_out * rows];
                // SAFETY: as above.
                assert!(unsafe { super::conv_i4(&q, sc, group, &x, win, step, len_out, &mut got) });
                let same = got
                    .iter()
                    .zip(&want)
                    .all(|(g, w)| g.to_bits() == w.to_bits());
                assert!(
                    same,
                    "rows {rows} c_in {c_in} k {k} stride {stride} group {group}"
                );
                let mut none = vec![0.0f32; len_out * rows];
                // SAFETY: as above. Input one short; weights one short; an odd group.
                unsafe {
                    let cut = &x[..x.len() - 1];
                    assert!(!super::conv_i4(
                        &q, sc, group, cut, win, step, len_out, &mut none
                    ));
                    let qc = &q[..q.len() - 1];
                    assert!(!super::conv_i4(
                        qc, sc, group, &x, win, step, len_out, &mut none
                    ));
                    assert!(!super::conv_i4(
                        &q, sc, 48, &x, win, step, len_out, &mut none
                    ));
                }
                assert!(none.iter().all(|&v| v == 0.0));
            }
        }
    }

    /// The narrow conv kernels give `matvec_i8` / `matvec_i4`'s bits at every position
    /// (`conv0`'s shape, windows of 1 to 16 columns, strides 1 to 3, weights and inputs
    /// over their whole ranges including -128, f32 and f16 scales, groups of 32 and 64),
    /// and refuse what they cannot run, writing nothing.
    #[test]
    fn narrow_convs_equal_matvec_per_position() {
        use crate::scales::Scales;
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        let mut next = crate::lcg::lcg(47u32);
        let mut r = || {
            let s = next();
            s >> 8
        };
        for (rows, c_in, k, stride, len_out) in [
            (32usize, 1usize, 5usize, 2usize, 180usize),
            (8, 3, 5, 2, 30),
            (16, 1, 1, 1, 9),
            (24, 2, 8, 3, 13),
            (8, 16, 1, 1, 5),
            (256, 1, 8, 1, 3),
        ] {
            let win = k * c_in;
            let step = stride * c_in;
            let x: Vec<i8> = (0..(len_out - 1) * step + win)
                .map(|_| (r() % 256) as u8 as i8)
                .collect();
            let w: Vec<i8> = (0..rows * win).map(|_| (r() % 256) as u8 as i8).collect();
            let mut want = vec![0.0f32; len_out * rows];
            for (j, y) in want.chunks_exact_mut(rows).enumerate() {
                // SAFETY: AVX2 checked above.
                assert!(unsafe { super::matvec_i8(&w, &x[j * step..j * step + win], y) });
            }
            let mut got = vec![f32::NAN; len_out * rows];
            // SAFETY: as above.
            assert!(unsafe { super::conv_i8_narrow(&w, &x, win, step, len_out, &mut got) });
            assert_eq!(got, want, "int8 rows {rows} win {win} step {step}");
            for group in [32usize, 64] {
                let q: Vec<u8> = (0..rows * group / 2).map(|_| r() as u8).collect();
                let s32: Vec<f32> = (0..rows)
                    .map(|_| (r() % 1000) as f32 * 1e-5 + 1e-4)
                    .collect();
                let s16: Vec<u16> = s32.iter().map(|&v| crate::half::f32_to_f16(v)).collect();
                for sc in [Scales::F32(&s32), Scales::F16(&s16)] {
                    let mut want = vec![0.0f32; len_out * rows];
                    for (j, y) in want.chunks_exact_mut(rows).enumerate() {
                        let xw = &x[j * step..j * step + win];
                        // SAFETY: AVX2 checked above.
                        assert!(unsafe { super::matvec_i4(&q, sc, group, xw, y) });
                    }
                    let mut got = vec![f32::NAN; len_out * rows];
                    // SAFETY: as above.
                    let ok = unsafe {
                        super::conv_i4_narrow(&q, sc, group, &x, win, step, len_out, &mut got)
                    };
                    assert!(ok);
                    let same = got
                        .iter()
                        .zip(&want)
                        .all(|(g, w)| g.to_bits() == w.to_bits());
                    assert!(same, "int4 rows {rows} win {win} group {group}");
                }
            }
        }
        // Refused: a window of 17, rows not a multiple of 8, input or weights short.
        let x = vec![1i8; 64];
        let w = vec![1i8; 8 * 17];
        let mut none = vec![0.0f32; 8 * 4];
        // SAFETY: AVX2 checked above.
        unsafe {
            assert!(!super::conv_i8_narrow(&w, &x, 17, 1, 4, &mut none));
            assert!(!super::conv_i8_narrow(&w, &x, 5, 1, 8, &mut none));
            assert!(!super::conv_i8_narrow(&w, &x[..6], 5, 1, 4, &mut none));
            assert!(!super::conv_i8_narrow(&w[..39], &x, 5, 1, 4, &mut none));
            let q = vec![0u8; 8 * 16];
            let sc = vec![1.0f32; 8];
            let sc = Scales::F32(&sc);
            assert!(!super::conv_i4_narrow(
                &q[..127],
                sc,
                32,
                &x,
                5,
                1,
                4,
                &mut none
            ));
            assert!(!super::conv_i4_narrow(
                &q,
                sc,
                32,
                &x[..6],
                5,
                1,
                4,
                &mut none
            ));
        }
        assert!(none.iter().all(|&v| v == 0.0));
    }

    /// Times the int8, int4 and int4g64 kernels alone on the paper network's layer shapes
    /// (conv windows called once per position), fastest of 1000 repetitions. A
    /// measurement, not a check: `cargo test -p vxs-runtime --release --lib kernel_times
    /// -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn kernel_times() {
        use crate::scales::Scales;
        use std::time::Instant;
        if !crate::Kernels::Avx2.supported() {
            return;
        }
        let mut next = crate::lcg::lcg(9u32);
        let mut r = || {
            let s = next();
            s >> 8
        };
        // (rows, cols, calls per step): conv0, conv1, conv2 per position, enc.fc, a
        // 512-input hidden layer, the GRU's gates.
        let shapes = [
            ("conv0", 32usize, 5usize, 180usize),
            ("conv1", 64, 160, 90),
            ("conv2", 128, 192, 90),
            ("enc.fc", 256, 11520, 1),
            ("post", 256, 512, 1),
            ("gru", 768, 256, 1),
        ];
        for (name, rows, cols, calls) in shapes {
            let w8: Vec<i8> = (0..rows * cols)
                .map(|_| ((r() % 255) as i32 - 127) as i8)
                .collect();
            let x: Vec<i8> = (0..cols)
                .map(|_| ((r() % 255) as i32 - 127) as i8)
                .collect();
            let (g32, g64) = (cols.div_ceil(32), cols.div_ceil(64));
            let q32: Vec<u8> = (0..rows * g32 * 16).map(|_| r() as u8).collect();
            let q64: Vec<u8> = (0..rows * g64 * 32).map(|_| r() as u8).collect();
            let s32 = vec![0.01f32; rows * g32];
            let s16 = vec![0x2000u16; rows * g64];
            let mut y = vec![0.0f32; rows];
            let t32 = crate::tiled_i4::TiledI4::new(&q32, Scales::F32(&s32), 32, rows, cols);
            let t64 = crate::tiled_i4::TiledI4::new(&q64, Scales::F16(&s16), 64, rows, cols);
            let (Some(t32), Some(t64)) = (t32, t64) else {
                panic!("{name}: no tiled copy");
            };
            let mut best = [f64::INFINITY; 5];
            for _ in 0..1000 {
                for (k, b) in best.iter_mut().enumerate() {
                    let t = Instant::now();
                    for _ in 0..calls {
                        // SAFETY: AVX2 checked above.
                        unsafe {
                            match k {
                                0 => super::matvec_i8(&w8, &x, &mut y),
                                1 => super::matvec_i4(&q32, Scales::F32(&s32), 32, &x, &mut y),
                                2 => super::matvec_i4(&q64, Scales::F16(&s16), 64, &x, &mut y),
                                3 => t32.matvec(&x, &mut y),
                                _ => t64.matvec(&x, &mut y),
                            }
                        };
                    }
                    *b = b.min(t.elapsed().as_secs_f64());
                }
            }
            println!(
                "{name} {rows}x{cols} x{calls}: int8 {:.1} us, int4 {:.1} us, int4g64 {:.1} us; \
                 tiled: int4 {:.1} us, int4g64 {:.1} us",
                best[0] * 1e6,
                best[1] * 1e6,
                best[2] * 1e6,
                best[3] * 1e6,
                best[4] * 1e6
            );
        }
    }
}
