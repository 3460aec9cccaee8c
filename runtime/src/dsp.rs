//! Int8 dot products shaped for the Cortex-M4/M7 DSP extension (SMLAD: two 16x16
//! multiply-accumulates per instruction), as CMSIS-NN does.
//!
//! Activations are packed once per layer input into 16-bit pairs in the order `SXTB16`
//! unpacks a weight word: for inputs `x0..x3`, word A = `(x0, x2)` and word B = `(x1, x3)`.
//! A weight word `w0..w3` then costs one load, two `SXTB16` and two `SMLAD` for four MACs.
//! On other targets the same primitives are emulated in plain Rust, so the host tests
//! exercise the packing and the ARM build only swaps three instructions. Integer sums are
//! exact, so both give bit-identical results to the portable kernel.

use crate::scales::{i4_layout, I4Layout};

/// Packs complete groups of four int8 activations into 16-bit pairs (two words per group).
pub fn pack_pairs(q: &[i8], out: &mut [u32]) {
    for (x, o) in q.chunks_exact(4).zip(out.chunks_exact_mut(2)) {
        if let ([x0, x1, x2, x3], [a, b]) = (x, o) {
            *a = half(*x0) | (half(*x2) << 16);
            *b = half(*x1) | (half(*x3) << 16);
        }
    }
}

#[inline(always)]
fn half(x: i8) -> u32 {
    x as i16 as u16 as u32
}

/// `sum w[i] * x[i]` over the first `4 * (w.len() / 4)` weights, reading `x` packed.
#[inline]
pub fn dot_packed(w: &[i8], xp: &[u32]) -> i32 {
    let mut acc0 = 0i32;
    let mut acc1 = 0i32;
    for (wc, xc) in w.chunks_exact(8).zip(xp.chunks_exact(4)) {
        if let ([w0, w1, w2, w3, w4, w5, w6, w7], &[a0, b0, a1, b1]) = (wc, xc) {
            let wa = u32::from_le_bytes([*w0 as u8, *w1 as u8, *w2 as u8, *w3 as u8]);
            let wb = u32::from_le_bytes([*w4 as u8, *w5 as u8, *w6 as u8, *w7 as u8]);
            acc0 = smlad(sxtb16(wa), a0, acc0);
            acc1 = smlad(sxtb16_ror8(wa), b0, acc1);
            acc0 = smlad(sxtb16(wb), a1, acc0);
            acc1 = smlad(sxtb16_ror8(wb), b1, acc1);
        }
    }
    // A last group of four.
    let done = w.len() / 8;
    let wt = w
        .get(8 * done..8 * done + 4)
        .and_then(|s| <[i8; 4]>::try_from(s).ok());
    let xt = xp
        .get(4 * done..4 * done + 2)
        .and_then(|s| <[u32; 2]>::try_from(s).ok());
    if let (Some([w0, w1, w2, w3]), Some([a, b])) = (wt, xt) {
        let wa = u32::from_le_bytes([w0 as u8, w1 as u8, w2 as u8, w3 as u8]);
        acc0 = smlad(sxtb16(wa), a, acc0);
        acc1 = smlad(sxtb16_ror8(wa), b, acc1);
    }
    acc0.wrapping_add(acc1)
}

/// `(w0 . x, w1 . x)` over the first `4 * (len / 4)` weights of two rows of equal length,
/// reading `x` packed: both rows share every input load.
///
/// On ARM the bulk (8 columns per iteration) is an assembly loop: 2 `LDRD` (inputs),
/// 4 `LDR` (weights), 8 `SXTB16`, 8 `SMLAD`, `SUBS` + `BNE`, i.e. 24 instructions for 16
/// multiply-accumulates (a hand-allocated body needs 10 registers; Rust intrinsics for the
/// same loop spill). The rest, and every other target, goes through [`dot_packed`].
#[inline]
pub fn dot2_packed(w0: &[i8], w1: &[i8], xp: &[u32]) -> (i32, i32) {
    let n = w0.len().min(w1.len()).min(2 * xp.len());
    #[cfg(target_arch = "arm")]
    {
        let iters = n / 8;
        if iters > 0 {
            // SAFETY: `8 * iters <= n` bytes of each row and `4 * iters <= n / 2` words of
            // `xp` exist (`n` is the shortest of the three).
            let (a0, a1) = unsafe { dot2_packed_asm(w0.as_ptr(), w1.as_ptr(), xp.as_ptr(), iters) };
            let done = 8 * iters;
            if n - done < 4 {
                return (a0, a1);
            }
            let xt = xp.get(done / 2..).unwrap_or(&[]);
            let (t0, t1) = (
                dot_packed(w0.get(done..n).unwrap_or(&[]), xt),
                dot_packed(w1.get(done..n).unwrap_or(&[]), xt),
            );
            return (a0.wrapping_add(t0), a1.wrapping_add(t1));
        }
    }
    let (h0, h1) = (w0.get(..n).unwrap_or(&[]), w1.get(..n).unwrap_or(&[]));
    (dot_packed(h0, xp), dot_packed(h1, xp))
}

/// `y[r] = (w_r . x) as f32` for every row of the row-major int8 matrix `w` (`y.len()`
/// rows of `cols`), `x` packed by [`pack_pairs`]. Rows go in pairs through the assembly
/// loop of [`dot2_packed`] with the shape checks done once per matrix, not per row (a
/// per-pair setup of slices and iterators cost as much as a 160-column row pair itself).
///
/// Needs `cols` a positive multiple of 8, `rows * cols` weights and `cols / 2` packed words;
/// returns `false` and leaves `y` alone otherwise.
pub fn matvec_packed(w: &[i8], cols: usize, xp: &[u32], y: &mut [f32]) -> bool {
    let rows = y.len();
    if cols == 0 || !cols.is_multiple_of(8) || w.len() < rows * cols || 2 * xp.len() < cols {
        return false;
    }
    let (pairs, last) = y.split_at_mut(rows / 2 * 2);
    #[cfg(target_arch = "arm")]
    {
        let mut p = w.as_ptr();
        for o in pairs.chunks_exact_mut(2) {
            // SAFETY: the two rows at `p` and `p + cols` lie inside `w` (`w.len() >= rows *
            // cols`, checked above, and `p` advances by two rows per pair), and `xp` holds
            // the `cols / 2` words the loop reads.
            let (a0, a1) = unsafe { dot2_packed_asm(p, p.add(cols), xp.as_ptr(), cols / 8) };
            if let [y0, y1] = o {
                *y0 = a0 as f32;
                *y1 = a1 as f32;
            }
            p = p.wrapping_add(2 * cols);
        }
    }
    #[cfg(not(target_arch = "arm"))]
    for (o, wr) in pairs.chunks_exact_mut(2).zip(w.chunks_exact(2 * cols)) {
        let (r0, r1) = wr.split_at(cols);
        let (a0, a1) = dot2_packed(r0, r1, xp);
        if let [y0, y1] = o {
            *y0 = a0 as f32;
            *y1 = a1 as f32;
        }
    }
    if let Some(y) = last.first_mut() {
        let r = w.get((rows - 1) * cols..rows * cols).unwrap_or(&[]);
        *y = dot_packed(r, xp) as f32;
    }
    true
}

/// The assembly loop of [`dot2_packed`]: `iters` times 8 columns of two rows.
///
/// # Safety
/// `8 * iters` readable bytes at `p0` and at `p1`, `4 * iters` words at `xp` (word-aligned,
/// as `LDRD` needs), `iters > 0`.
#[cfg(target_arch = "arm")]
#[inline(always)]
unsafe fn dot2_packed_asm(
    p0: *const i8,
    p1: *const i8,
    xp: *const u32,
    iters: usize,
) -> (i32, i32) {
    let (mut a0, mut a1) = (0i32, 0i32);
    // SAFETY: by the caller's contract every load stays inside its slice (each iteration
    // reads 8 bytes of each row and 16 bytes of `xp`, post-incrementing the pointers, which
    // are copies). Unaligned LDR is allowed on ARMv7E-M; LDRD reads the aligned `xp`.
    // The loop only reads memory and touches no stack.
    unsafe {
        core::arch::asm!(
            "2:",
            "ldrd {x0}, {x1}, [{xp}], #8",
            "ldr {w}, [{p0}], #4",
            "sxtb16 {t}, {w}",
            "smlad {a0}, {t}, {x0}, {a0}",
            "sxtb16 {t}, {w}, ror #8",
            "smlad {a0}, {t}, {x1}, {a0}",
            "ldr {w}, [{p1}], #4",
            "sxtb16 {t}, {w}",
            "smlad {a1}, {t}, {x0}, {a1}",
            "sxtb16 {t}, {w}, ror #8",
            "smlad {a1}, {t}, {x1}, {a1}",
            "ldrd {x0}, {x1}, [{xp}], #8",
            "ldr {w}, [{p0}], #4",
            "sxtb16 {t}, {w}",
            "smlad {a0}, {t}, {x0}, {a0}",
            "sxtb16 {t}, {w}, ror #8",
            "smlad {a0}, {t}, {x1}, {a0}",
            "ldr {w}, [{p1}], #4",
            "sxtb16 {t}, {w}",
            "smlad {a1}, {t}, {x0}, {a1}",
            "sxtb16 {t}, {w}, ror #8",
            "smlad {a1}, {t}, {x1}, {a1}",
            "subs {n}, {n}, #1",
            "bne 2b",
            xp = inout(reg) xp => _,
            p0 = inout(reg) p0 => _,
            p1 = inout(reg) p1 => _,
            n = inout(reg) iters => _,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            x0 = out(reg) _,
            x1 = out(reg) _,
            w = out(reg) _,
            t = out(reg) _,
            options(nostack, readonly),
        );
    }
    (a0, a1)
}

/// Packs int8 activations for the int4 kernels: per 8 inputs four words
/// `(x0, x4) (x1, x5) (x2, x6) (x3, x7)`, the halfword pairs whose weights
/// `(w << 12) & 0xF000_F000`, `(w << 8) & ..`, `(w << 4) & ..` and `w & ..` cut out of one
/// 32-bit word of eight int4 weights (see [`matvec_i4`]). A last partial group of 8 is
/// packed with zeros for the missing inputs. Packs `min(ceil(q.len() / 8), out.len() / 4)`
/// groups.
pub fn pack_i4(q: &[i8], out: &mut [u32]) {
    let oct = q.chunks_exact(8);
    let tail = oct.remainder();
    let mut words = out.chunks_exact_mut(4);
    for (x, o) in oct.zip(&mut words) {
        if let ([x0, x1, x2, x3, x4, x5, x6, x7], [a, b, c, d]) = (x, o) {
            *a = half(*x0) | (half(*x4) << 16);
            *b = half(*x1) | (half(*x5) << 16);
            *c = half(*x2) | (half(*x6) << 16);
            *d = half(*x3) | (half(*x7) << 16);
        }
    }
    if !tail.is_empty() {
        if let Some(o) = words.next() {
            let x = |i: usize| tail.get(i).map_or(0, |&v| half(v));
            for (k, w) in o.iter_mut().enumerate() {
                *w = x(k) | (x(k + 4) << 16);
            }
        }
    }
}

/// Inputs per int4 block, the unit of the int4 kernels: every group is whole blocks.
pub const I4_BLOCK: usize = 32;
/// Bytes of one int4 block (32 weights) of one row.
#[cfg(target_arch = "arm")]
const I4_BLOCK_BYTES: usize = 16;

/// Eight columns of two rows of [`dot2_i4_raw`]'s assembly: 2 `LDRD` (inputs), 2 `LDR`
/// (weights), 8 `AND` (each moves one nibble pair into the top 4 bits of the two halfwords,
/// shifted-register operand, mask `0xF000_F000`), 8 `SMLAD`: 20 instructions for 16
/// multiply-accumulates. Written out rather than with `.rept`: LLVM sizes inline assembly
/// by its source lines, and a `.rept` block longer than it looks put nearby branches and
/// literal loads out of range ("out of range pc-relative fixup value").
#[cfg(target_arch = "arm")]
macro_rules! i4_octet {
    () => {
        concat!(
            "ldrd {x0}, {x1}, [{xp}], #8\n",
            "ldr {w0}, [{p0}], #4\n",
            "ldr {w1}, [{p1}], #4\n",
            "and {t}, {m}, {w0}, lsl #12\n",
            "smlad {a0}, {t}, {x0}, {a0}\n",
            "and {t}, {m}, {w0}, lsl #8\n",
            "smlad {a0}, {t}, {x1}, {a0}\n",
            "and {t}, {m}, {w1}, lsl #12\n",
            "smlad {a1}, {t}, {x0}, {a1}\n",
            "and {t}, {m}, {w1}, lsl #8\n",
            "smlad {a1}, {t}, {x1}, {a1}\n",
            "ldrd {x0}, {x1}, [{xp}], #8\n",
            "and {t}, {m}, {w0}, lsl #4\n",
            "smlad {a0}, {t}, {x0}, {a0}\n",
            "and {t}, {m}, {w0}\n",
            "smlad {a0}, {t}, {x1}, {a0}\n",
            "and {t}, {m}, {w1}, lsl #4\n",
            "smlad {a1}, {t}, {x0}, {a1}\n",
            "and {t}, {m}, {w1}\n",
            "smlad {a1}, {t}, {x1}, {a1}\n",
        )
    };
}

/// Integer dot products of `OCTETS` (1, 4 = one block of 32 inputs, or 8) times 8 int4
/// weights of two rows with inputs packed by [`pack_i4`], in straight-line assembly;
/// advances the three pointers past what it read, so a caller walking a matrix group by
/// group does no slicing. Every weight enters `SMLAD` as the top nibble of a halfword, i.e.
/// as the exact signed `4096 q`, so the sums are `4096` times the dot products (exact in
/// i32: at most 64 inputs, `64 * 4096 * 8 * 128 < 2^31`) and are shifted back.
///
/// # Safety
/// `4 * OCTETS` readable bytes at `*p0` and at `*p1` and `4 * OCTETS` words at `*xp`
/// (word-aligned, for `LDRD`).
#[cfg(target_arch = "arm")]
#[inline(always)]
unsafe fn dot2_i4_raw<const OCTETS: usize>(
    p0: &mut *const u8,
    p1: &mut *const u8,
    xp: &mut *const u32,
) -> (i32, i32) {
    let (mut a0, mut a1) = (0i32, 0i32);
    macro_rules! run {
        ($($oct:expr),*) => {
            core::arch::asm!(
                $($oct),*,
                p0 = inout(reg) *p0,
                p1 = inout(reg) *p1,
                xp = inout(reg) *xp,
                m = in(reg) 0xF000_F000u32,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                w0 = out(reg) _,
                w1 = out(reg) _,
                x0 = out(reg) _,
                x1 = out(reg) _,
                t = out(reg) _,
                options(nostack, readonly),
            )
        };
    }
    // SAFETY: by the caller's contract every load stays inside the caller's slices; the
    // code only reads memory and touches no stack. Unaligned LDR is allowed on ARMv7E-M.
    unsafe {
        match OCTETS {
            8 => run!(
                i4_octet!(),
                i4_octet!(),
                i4_octet!(),
                i4_octet!(),
                i4_octet!(),
                i4_octet!(),
                i4_octet!(),
                i4_octet!()
            ),
            4 => run!(i4_octet!(), i4_octet!(), i4_octet!(), i4_octet!()),
            _ => run!(i4_octet!()),
        }
    }
    (a0 >> 12, a1 >> 12)
}

/// The ARM loop of [`matvec_i4`] for groups of `GO` octets (`GO / 4` blocks) (shapes checked by the caller:
/// `q` holds `rows * row_bytes` bytes, `scales` `rows * groups` values, `xp`
/// `ceil(cols / 8) * 4` words). Raw pointers walk each row pair group by group; per group
/// pair the glue is two scale loads and converts, two integer converts and two
/// multiply-adds. A last partial block runs only its octets that hold inputs.
#[cfg(target_arch = "arm")]
#[inline(always)]
fn i4_rows_arm<T: Copy, const GO: usize>(
    q: &[u8],
    scales: &[T],
    to_f32: &impl Fn(T) -> f32,
    cols: usize,
    xp: &[u32],
    y: &mut [f32],
) {
    const { assert!(GO == 4 || GO == 8) };
    let bpg = GO / 4;
    let rows = y.len();
    let whole = cols / I4_BLOCK;
    let tail = (cols % I4_BLOCK).div_ceil(8);
    let groups = cols.div_ceil(I4_BLOCK * bpg);
    let (full, rem) = (whole / bpg, whole % bpg);
    let row_bytes = groups * bpg * I4_BLOCK_BYTES;
    let (pairs, last) = y.split_at_mut(rows / 2 * 2);
    let pair = |r0: usize, r1: usize| -> (f32, f32) {
        let (mut p0, mut p1) = (
            q.as_ptr().wrapping_add(r0 * row_bytes),
            q.as_ptr().wrapping_add(r1 * row_bytes),
        );
        let (mut s0, mut s1) = (
            scales.as_ptr().wrapping_add(r0 * groups),
            scales.as_ptr().wrapping_add(r1 * groups),
        );
        let mut x = xp.as_ptr();
        let (mut y0, mut y1) = (0.0f32, 0.0f32);
        // SAFETY: rows r0, r1 < rows, so each row's `row_bytes` bytes and `groups` scales
        // lie inside `q` and `scales`; the loops read `full * bpg + rem` whole blocks and
        // `tail` octets of each row (no more than `row_bytes`) and of `xp` (4 words per
        // octet: ceil(cols / 8) * 4 in all), and `groups = full + (rem + tail > 0)` scales
        // per row, advancing the pointers by exactly what they read.
        unsafe {
            for _ in 0..full {
                let (a0, a1) = dot2_i4_raw::<GO>(&mut p0, &mut p1, &mut x);
                y0 += a0 as f32 * to_f32(*s0);
                y1 += a1 as f32 * to_f32(*s1);
                s0 = s0.add(1);
                s1 = s1.add(1);
            }
            if rem + tail > 0 {
                let (mut a0, mut a1) = (0i32, 0i32);
                for _ in 0..rem {
                    let (d0, d1) = dot2_i4_raw::<4>(&mut p0, &mut p1, &mut x);
                    a0 = a0.wrapping_add(d0);
                    a1 = a1.wrapping_add(d1);
                }
                for _ in 0..tail {
                    let (d0, d1) = dot2_i4_raw::<1>(&mut p0, &mut p1, &mut x);
                    a0 = a0.wrapping_add(d0);
                    a1 = a1.wrapping_add(d1);
                }
                y0 += a0 as f32 * to_f32(*s0);
                y1 += a1 as f32 * to_f32(*s1);
            }
        }
        (y0, y1)
    };
    for (i, o) in pairs.chunks_exact_mut(2).enumerate() {
        if let [o0, o1] = o {
            (*o0, *o1) = pair(2 * i, 2 * i + 1);
        }
    }
    if let Some(yl) = last.first_mut() {
        // The last of an odd number of rows, paired with itself (second result dropped).
        *yl = pair(rows - 1, rows - 1).0;
    }
}

/// Portable twin of [`dot2_i4_raw`] on slices (the same instruction-level algebra, so the
/// host tests check the top-nibble trick): octets of `w0`, `w1` (4 bytes each) against
/// `xp` (4 words each), as many as all three hold.
#[cfg(not(target_arch = "arm"))]
#[inline(always)]
fn dot2_i4_blocks(w0: &[u8], w1: &[u8], xp: &[u32]) -> (i32, i32) {
    let mut a = [0i32; 2];
    for (acc, w) in a.iter_mut().zip([w0, w1]) {
        for (wc, xc) in w.chunks_exact(4).zip(xp.chunks_exact(4)) {
            if let ([b0, b1, b2, b3], &[x04, x15, x26, x37]) = (wc, xc) {
                let wv = u32::from_le_bytes([*b0, *b1, *b2, *b3]);
                const M: u32 = 0xF000_F000;
                *acc = smlad((wv << 12) & M, x04, *acc);
                *acc = smlad((wv << 8) & M, x15, *acc);
                *acc = smlad((wv << 4) & M, x26, *acc);
                *acc = smlad(wv & M, x37, *acc);
            }
        }
    }
    (a[0] >> 12, a[1] >> 12)
}

/// `y[r] = sum_g scale(r, g) * (w_r . x over group g)` for a whole grouped int4 matrix
/// (`y.len()` rows of `cols` inputs, each row `ceil(cols / group)` groups of `group / 2`
/// bytes, two's complement nibbles, low nibble first; `scales[r * groups + g]` through
/// `to_f32`), `x` packed by [`pack_i4`] (`xp`: `ceil(cols / 8) * 4` words).
///
/// Two rows per pass share every input load. One 32-bit word holds 8 weights; `AND` with
/// `0xF000_F000` of the word shifted left by 12, 8, 4, 0 puts the nibble pairs `(q0, q4)`,
/// `(q1, q5)`, `(q2, q6)`, `(q3, q7)` into the top bits of two halfwords, which read as the
/// signed `4096 q`, and `SMLAD` multiplies them with the packed inputs: 10 instructions per
/// 8 MACs and row plus the shared input loads, no sign extension, no offset. Each group's
/// integer sum (exact: at most 64 inputs per assembly call on ARM, `64 * 4096 * 8 * 128 <
/// 2^31`; groups of at most 256 elsewhere) is shifted back by 12 and gets one f32
/// multiply-add per row: `y += acc as f32 * scale`, groups in order (the same f32
/// operations as the per-element reference, so the results are bit-identical).
///
/// Needs `cols > 0`, `group` a multiple of 32 (on ARM: 32 or 64, the file's two grouped
/// precisions; elsewhere at most 256) and `ceil(cols / 8) * 4` packed words, with the packed
/// inputs past `cols` zero (as [`pack_i4`] leaves them; padding blocks past `cols` in the
/// last group are skipped); returns `false` and leaves `y` alone otherwise.
pub fn matvec_i4<T: Copy>(
    q: &[u8],
    scales: &[T],
    to_f32: impl Fn(T) -> f32,
    group: usize,
    cols: usize,
    xp: &[u32],
    y: &mut [f32],
) -> bool {
    let rows = y.len();
    // The ARM path computes the layout itself (`i4_rows_arm`).
    #[cfg_attr(target_arch = "arm", allow(unused_variables))]
    let Some(I4Layout { groups, row_bytes }) = i4_layout(q.len(), scales.len(), group, rows, cols) else {
        return false;
    };
    let bpg = group / I4_BLOCK;
    let supported = if cfg!(target_arch = "arm") {
        bpg == 1 || bpg == 2
    } else {
        bpg <= 8
    };
    let ok = supported && xp.len() >= cols.div_ceil(8) * 4;
    if !ok {
        return false;
    }
    #[cfg(target_arch = "arm")]
    {
        match bpg {
            1 => i4_rows_arm::<T, 4>(q, scales, &to_f32, cols, xp, y),
            2 => i4_rows_arm::<T, 8>(q, scales, &to_f32, cols, xp, y),
            _ => return false,
        }
    }
    #[cfg(not(target_arch = "arm"))]
    {
        let (pairs, last) = y.split_at_mut(rows / 2 * 2);
        // Row pairs (and the last of an odd count, paired with itself: second result
        // dropped), group by group through the portable twin of the assembly.
        let pair = |r: usize, r1: usize| -> (f32, f32) {
            let (mut y0, mut y1) = (0.0f32, 0.0f32);
            let s0 = scales.get(r * groups..(r + 1) * groups).unwrap_or(&[]);
            let s1 = scales.get(r1 * groups..(r1 + 1) * groups).unwrap_or(&[]);
            for (g, (&sc0, &sc1)) in s0.iter().zip(s1).enumerate() {
                // Octets of group g that hold inputs, 4 bytes of each row and 4 words each.
                let n = 4 * (cols - g * group).min(group).div_ceil(8);
                let (b, xb) = (g * group / 2, g * group / 2);
                let w = |r: usize| q.get(r * row_bytes + b..).and_then(|w| w.get(..n));
                let xs = xp.get(xb..xb + n);
                let (a0, a1) = match (w(r), w(r1), xs) {
                    (Some(w0), Some(w1), Some(xs)) => dot2_i4_blocks(w0, w1, xs),
                    _ => (0, 0),
                };
                y0 += a0 as f32 * to_f32(sc0);
                y1 += a1 as f32 * to_f32(sc1);
            }
            (y0, y1)
        };
        for (i, o) in pairs.chunks_exact_mut(2).enumerate() {
            if let [o0, o1] = o {
                (*o0, *o1) = pair(2 * i, 2 * i + 1);
            }
        }
        if let Some(yl) = last.first_mut() {
            *yl = pair(rows - 1, rows - 1).0;
        }
    }
    true
}

#[cfg(target_arch = "arm")]
#[inline(always)]
fn sxtb16(x: u32) -> u32 {
    let r: u32;
    // SAFETY: a pure register-to-register DSP instruction (ARMv7E-M), no memory access.
    unsafe {
        core::arch::asm!("sxtb16 {0}, {1}", out(reg) r, in(reg) x, options(pure, nomem, nostack));
    }
    r
}

#[cfg(target_arch = "arm")]
#[inline(always)]
fn sxtb16_ror8(x: u32) -> u32 {
    let r: u32;
    // SAFETY: as `sxtb16`.
    unsafe {
        core::arch::asm!("sxtb16 {0}, {1}, ror #8", out(reg) r, in(reg) x, options(pure, nomem, nostack));
    }
    r
}

#[cfg(target_arch = "arm")]
#[inline(always)]
fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: as `sxtb16`; SMLAD only sets the Q flag on overflow, which nothing reads.
    unsafe {
        core::arch::asm!("smlad {0}, {1}, {2}, {3}", out(reg) r, in(reg) a, in(reg) b, in(reg) acc, options(pure, nomem, nostack));
    }
    r
}

/// Portable `SXTB16`: sign-extends bytes 0 and 2 into the two halfwords.
#[cfg(not(target_arch = "arm"))]
#[inline(always)]
fn sxtb16(x: u32) -> u32 {
    half(x as u8 as i8) | (half((x >> 16) as u8 as i8) << 16)
}

/// Portable `SXTB16 ..., ROR #8`: bytes 1 and 3.
#[cfg(not(target_arch = "arm"))]
#[inline(always)]
fn sxtb16_ror8(x: u32) -> u32 {
    sxtb16(x.rotate_right(8))
}

/// Portable `SMLAD`: `acc + lo(a) * lo(b) + hi(a) * hi(b)`, halfwords signed.
#[cfg(not(target_arch = "arm"))]
#[inline(always)]
fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let lo = (a as u16 as i16 as i32) * (b as u16 as i16 as i32);
    let hi = ((a >> 16) as u16 as i16 as i32) * ((b >> 16) as u16 as i16 as i32);
    acc.wrapping_add(lo).wrapping_add(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_dot_equals_plain_dot() {
        let mut next = crate::lcg::lcg(7u32);
        let mut r = || {
            let s = next();
            (s >> 24) as u8 as i8
        };
        for n in [0usize, 4, 8, 12, 32, 36, 100, 11520] {
            let w: Vec<i8> = (0..n).map(|_| r()).collect();
            let mut x: Vec<i8> = (0..n).map(|_| r()).collect();
            x[..n.min(2)].fill(-128);
            let mut xp = vec![0u32; n / 2];
            pack_pairs(&x, &mut xp);
            let want: i32 = w.iter().zip(&x).map(|(&a, &b)| a as i32 * b as i32).sum();
            assert_eq!(dot_packed(&w, &xp), want, "n = {n}");
        }
    }

    #[test]
    fn two_row_dot_equals_plain_dot() {
        let mut next = crate::lcg::lcg(11u32);
        let mut r = || {
            let s = next();
            (s >> 24) as u8 as i8
        };
        for n in [0usize, 4, 8, 12, 16, 20, 160, 11520] {
            let w: Vec<i8> = (0..2 * n).map(|_| r()).collect();
            let x: Vec<i8> = (0..n).map(|_| r()).collect();
            let mut xp = vec![0u32; n / 2];
            pack_pairs(&x, &mut xp);
            let (w0, w1) = w.split_at(n);
            let plain =
                |w: &[i8]| -> i32 { w.iter().zip(&x).map(|(&a, &b)| a as i32 * b as i32).sum() };
            assert_eq!(dot2_packed(w0, w1, &xp), (plain(w0), plain(w1)), "n = {n}");
        }
    }

    /// The int4 matrix kernel equals a plain per-element loop (integer sum per group, then
    /// `y += sum * scale` in group order): odd and even row counts, groups of 32 and 64,
    /// partial last groups and blocks (columns not a multiple of 32 or of 8), every nibble
    /// value and inputs of -128 and 127.
    #[test]
    fn int4_matvec_equals_plain() {
        let mut next = crate::lcg::lcg(5u32);
        let mut r = || {
            let s = next();
            s >> 8
        };
        for (rows, cols, group) in [
            (1usize, 32usize, 32usize),
            (2, 32, 64),
            (3, 96, 64),
            (4, 288, 64),
            (5, 64, 32),
            (6, 160, 64),
            (7, 192, 32),
            (3, 5, 32),
            (4, 34, 64),
            (5, 100, 64),
            (2, 47, 32),
        ] {
            let groups = cols.div_ceil(group);
            let row_bytes = groups * group / 2;
            let w: Vec<u8> = (0..rows * row_bytes).map(|_| r() as u8).collect();
            let mut x: Vec<i8> = (0..cols).map(|_| (r() % 255) as u8 as i8).collect();
            x[0] = -128;
            x[cols - 1] = 127;
            let scales: Vec<f32> = (0..rows * groups)
                .map(|_| 0.01 + (r() % 100) as f32 * 1e-3)
                .collect();
            let mut xp = vec![0u32; cols.div_ceil(8) * 4];
            pack_i4(&x, &mut xp);
            let nib = |b: u8, hi: bool| -> i32 {
                let v = if hi { b >> 4 } else { b & 0xF };
                ((v << 4) as i8 >> 4) as i32
            };
            let mut want = vec![0.0f32; rows];
            for (ro, yw) in want.iter_mut().enumerate() {
                for g in 0..groups {
                    let mut acc = 0i32;
                    for c in g * group..((g + 1) * group).min(cols) {
                        let b = w[ro * row_bytes + c / 2];
                        acc += nib(b, c % 2 == 1) * x[c] as i32;
                    }
                    *yw += acc as f32 * scales[ro * groups + g];
                }
            }
            let mut got = vec![0.0f32; rows];
            assert!(matvec_i4(&w, &scales, |v| v, group, cols, &xp, &mut got));
            assert_eq!(got, want, "{rows} x {cols}, groups of {group}");
            // Too few words, scales or weights: refused, output untouched.
            let mut none = vec![7.0f32; rows];
            let n = |v: &mut [f32]| {
                matvec_i4(&w, &scales, |v| v, group, cols, &xp[1..], v)
                    || matvec_i4(&w, &scales[1..], |v| v, group, cols, &xp, v)
                    || matvec_i4(&w[1..], &scales, |v| v, group, cols, &xp, v)
            };
            assert!(!n(&mut none));
            assert!(none.iter().all(|&v| v == 7.0));
        }
    }
}
