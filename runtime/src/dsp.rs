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
}
