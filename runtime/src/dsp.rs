//! Int8 dot products shaped for the Cortex-M4/M7 DSP extension (SMLAD: two 16x16
//! multiply-accumulates per instruction), as CMSIS-NN does.
//!
//! Activations are packed once per layer input into 16-bit pairs in the order `SXTB16`
//! unpacks a weight word: for inputs `x0..x3`, word A = `(x0, x2)` and word B = `(x1, x3)`.
//! A weight word `w0..w3` then costs one load, two `SXTB16` and two `SMLAD` for four MACs.
//! On other targets the same primitives are emulated in plain Rust, so the host tests
//! exercise the packing and the ARM build only swaps three instructions. Integer sums are
//! exact, so both give bit-identical results to the portable kernel.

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

/// Packs int8 activations for the int4 kernel: per 8 inputs four words
/// `(x0, x4) (x2, x6) (x1, x5) (x3, x7)`, the order in which `SXTB16` takes the nibbles of
/// one 32-bit word of int4 weights apart (see [`dot2_i4_block`]).
pub fn pack_quads(q: &[i8], out: &mut [u32]) {
    for (x, o) in q.chunks_exact(8).zip(out.chunks_exact_mut(4)) {
        if let ([x0, x1, x2, x3, x4, x5, x6, x7], [a, b, c, d]) = (x, o) {
            *a = half(*x0) | (half(*x4) << 16);
            *b = half(*x2) | (half(*x6) << 16);
            *c = half(*x1) | (half(*x5) << 16);
            *d = half(*x3) | (half(*x7) << 16);
        }
    }
}

/// Bytes of one int4 block (32 weights).
pub const I4_BLOCK_BYTES: usize = 16;
/// Packed words ([`pack_quads`]) of one int4 block's 32 inputs.
pub const I4_BLOCK_WORDS: usize = 16;

/// A quarter of [`dot2_i4_block`]'s assembly (8 columns of two rows). Written out four
/// times rather than with `.rept`: LLVM sizes inline assembly by its source lines, and a
/// `.rept` four times longer than it looks put nearby branches and literal loads out of
/// range ("out of range pc-relative fixup value") in large inlined callers.
#[cfg(target_arch = "arm")]
macro_rules! i4_quarter {
    () => {
        concat!(
            "ldr {w0}, [{p0}], #4\n",
            "ldr {w1}, [{p1}], #4\n",
            "ldrd {x0}, {x1}, [{xp}], #8\n",
            "lsl {t}, {w0}, #4\n",
            "and {t}, {t}, #0xF0F0F0F0\n",
            "sxtb16 {u}, {t}\n",
            "smlad {a0}, {u}, {x0}, {a0}\n",
            "sxtb16 {u}, {t}, ror #8\n",
            "smlad {a0}, {u}, {x1}, {a0}\n",
            "lsl {t}, {w1}, #4\n",
            "and {t}, {t}, #0xF0F0F0F0\n",
            "sxtb16 {u}, {t}\n",
            "smlad {a1}, {u}, {x0}, {a1}\n",
            "sxtb16 {u}, {t}, ror #8\n",
            "smlad {a1}, {u}, {x1}, {a1}\n",
            "ldrd {x0}, {x1}, [{xp}], #8\n",
            "and {t}, {w0}, #0xF0F0F0F0\n",
            "sxtb16 {u}, {t}\n",
            "smlad {a0}, {u}, {x0}, {a0}\n",
            "sxtb16 {u}, {t}, ror #8\n",
            "smlad {a0}, {u}, {x1}, {a0}\n",
            "and {t}, {w1}, #0xF0F0F0F0\n",
            "sxtb16 {u}, {t}\n",
            "smlad {a1}, {u}, {x0}, {a1}\n",
            "sxtb16 {u}, {t}, ror #8\n",
            "smlad {a1}, {u}, {x1}, {a1}\n",
        )
    };
}

/// The assembly loop of [`dot2_i4_run`] on raw pointers that it advances past the `n`
/// blocks it reads, so a caller walking a matrix group by group does no slicing.
///
/// # Safety
/// `n > 0`; `16 * n` readable bytes at `*p0` and at `*p1` and `16 * n` words at `*xp`
/// (word-aligned, for `LDRD`).
#[cfg(target_arch = "arm")]
#[inline(always)]
pub unsafe fn dot2_i4_run_raw(
    p0: &mut *const u8,
    p1: &mut *const u8,
    xp: &mut *const u32,
    n: usize,
) -> (i32, i32) {
    let (mut a0, mut a1) = (0i32, 0i32);
    // SAFETY: by the caller's contract every load stays inside the caller's slices; the
    // loop only reads memory and touches no stack.
    unsafe {
        core::arch::asm!(
            "2:",
            i4_quarter!(),
            i4_quarter!(),
            i4_quarter!(),
            i4_quarter!(),
            "subs {n}, {n}, #1",
            "bne 2b",
            p0 = inout(reg) *p0,
            p1 = inout(reg) *p1,
            xp = inout(reg) *xp,
            n = inout(reg) n => _,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            w0 = out(reg) _,
            w1 = out(reg) _,
            x0 = out(reg) _,
            x1 = out(reg) _,
            t = out(reg) _,
            u = out(reg) _,
            options(nostack, readonly),
        );
    }
    (a0 >> 4, a1 >> 4)
}

/// [`dot2_i4_block`] over every whole block the three slices share (`min(w0.len() / 16,
/// w1.len() / 16, xp.len() / 16)` blocks), summed. On ARM one assembly loop runs them all
/// (12 registers: pointers, count, sums, two weight words, two input words, two temps), so
/// the caller's per-group work is only slicing and the scale.
#[inline(always)]
pub fn dot2_i4_run(w0: &[u8], w1: &[u8], xp: &[u32]) -> (i32, i32) {
    let n = (w0.len() / I4_BLOCK_BYTES)
        .min(w1.len() / I4_BLOCK_BYTES)
        .min(xp.len() / I4_BLOCK_WORDS);
    #[cfg(target_arch = "arm")]
    {
        if n == 0 {
            return (0, 0);
        }
        let (mut a0, mut a1) = (0i32, 0i32);
        // SAFETY: `n` blocks of 16 bytes exist in `w0` and `w1` and of 16 words in `xp`
        // (word-aligned for LDRD), so every load stays inside its slice; the pointers are
        // copies advanced by post-increment; no stack, no writes.
        unsafe {
            core::arch::asm!(
                "2:",
                i4_quarter!(),
                i4_quarter!(),
                i4_quarter!(),
                i4_quarter!(),
                "subs {n}, {n}, #1",
                "bne 2b",
                p0 = inout(reg) w0.as_ptr() => _,
                p1 = inout(reg) w1.as_ptr() => _,
                xp = inout(reg) xp.as_ptr() => _,
                n = inout(reg) n => _,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                w0 = out(reg) _,
                w1 = out(reg) _,
                x0 = out(reg) _,
                x1 = out(reg) _,
                t = out(reg) _,
                u = out(reg) _,
                options(nostack, readonly),
            );
        }
        (a0 >> 4, a1 >> 4)
    }
    #[cfg(not(target_arch = "arm"))]
    {
        let (mut a0, mut a1) = (0i32, 0i32);
        let blocks = w0
            .chunks_exact(I4_BLOCK_BYTES)
            .zip(w1.chunks_exact(I4_BLOCK_BYTES))
            .zip(xp.chunks_exact(I4_BLOCK_WORDS))
            .take(n);
        for ((b0, b1), x) in blocks {
            if let (Ok(b0), Ok(b1), Ok(x)) = (b0.try_into(), b1.try_into(), x.try_into()) {
                let (d0, d1) = dot2_i4_block(b0, b1, x);
                a0 = a0.wrapping_add(d0);
                a1 = a1.wrapping_add(d1);
            }
        }
        (a0, a1)
    }
}

/// Integer dot products of one block of 32 int4 weights (16 bytes, low nibble first) of two
/// rows with 32 inputs packed by [`pack_quads`].
///
/// A weight word holds 8 nibbles; `(w << 4) & 0xF0F0_F0F0` and `w & 0xF0F0_F0F0` move them
/// into the high half of each byte so `SXTB16` sign-extends `16 * w`: the sums come out
/// times 16 and are shifted back (exact: every term is a multiple of 16).
#[inline(always)]
pub fn dot2_i4_block(
    w0: &[u8; I4_BLOCK_BYTES],
    w1: &[u8; I4_BLOCK_BYTES],
    xp: &[u32; I4_BLOCK_WORDS],
) -> (i32, i32) {
    #[cfg(target_arch = "arm")]
    {
        let (mut a0, mut a1) = (0i32, 0i32);
        // SAFETY: reads exactly the 16 bytes of `w0` and of `w1` and the 64 bytes of `xp`
        // (word-aligned, for LDRD) through post-incremented copies of their pointers; no
        // stack, no writes.
        unsafe {
            core::arch::asm!(
                i4_quarter!(),
                i4_quarter!(),
                i4_quarter!(),
                i4_quarter!(),
                p0 = inout(reg) w0.as_ptr() => _,
                p1 = inout(reg) w1.as_ptr() => _,
                xp = inout(reg) xp.as_ptr() => _,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                w0 = out(reg) _,
                w1 = out(reg) _,
                x0 = out(reg) _,
                x1 = out(reg) _,
                t = out(reg) _,
                u = out(reg) _,
                options(nostack, readonly),
            );
        }
        (a0 >> 4, a1 >> 4)
    }
    #[cfg(not(target_arch = "arm"))]
    {
        let mut a = [0i32; 2];
        for (acc, w) in a.iter_mut().zip([w0, w1]) {
            for (wc, xc) in w.chunks_exact(4).zip(xp.chunks_exact(4)) {
                if let ([b0, b1, b2, b3], &[x04, x26, x15, x37]) = (wc, xc) {
                    let wv = u32::from_le_bytes([*b0, *b1, *b2, *b3]);
                    let lo = (wv << 4) & 0xF0F0_F0F0;
                    let hi = wv & 0xF0F0_F0F0;
                    *acc = smlad(sxtb16(lo), x04, *acc);
                    *acc = smlad(sxtb16_ror8(lo), x26, *acc);
                    *acc = smlad(sxtb16(hi), x15, *acc);
                    *acc = smlad(sxtb16_ror8(hi), x37, *acc);
                }
            }
        }
        (a[0] >> 4, a[1] >> 4)
    }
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
        let mut s = 7u32;
        let mut r = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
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
        let mut s = 11u32;
        let mut r = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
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

    #[test]
    fn int4_block_equals_plain_dot() {
        let mut s = 5u32;
        let mut r = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            s >> 8
        };
        for _ in 0..50 {
            let v: Vec<i32> = (0..64).map(|_| (r() % 15) as i32 - 7).collect();
            let mut x: Vec<i8> = (0..32).map(|_| (r() % 255) as i32 as u8 as i8).collect();
            x[0] = -128;
            let bytes: Vec<u8> = v
                .chunks_exact(2)
                .map(|p| (p[0] as u8 & 0xF) | ((p[1] as u8 & 0xF) << 4))
                .collect();
            let mut xp = [0u32; I4_BLOCK_WORDS];
            pack_quads(&x, &mut xp);
            let w0: [u8; 16] = bytes[..16].try_into().unwrap();
            let w1: [u8; 16] = bytes[16..].try_into().unwrap();
            let plain = |v: &[i32]| -> i32 { v.iter().zip(&x).map(|(&a, &b)| a * b as i32).sum() };
            assert_eq!(
                dot2_i4_block(&w0, &w1, &xp),
                (plain(&v[..32]), plain(&v[32..]))
            );
        }
    }
}
