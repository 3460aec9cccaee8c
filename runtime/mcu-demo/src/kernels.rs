//! Prototype matrix-vector kernels for the Cortex-M7, measured by the `kernels` binary.
//!
//! They were written to find a kernel design below 2 instructions per multiply-accumulate
//! and stay as the measured record; the runtime ships its own copies of the winners
//! (`runtime/src/dsp.rs`: `dot2_packed`, `dot2_i4_run`), which every firmware gets. Layout: weights row-major `[rows, cols]`, `cols` a
//! multiple of 4 and `rows` a multiple of 4 for the blocked kernels.
//!
//! The int8 design: the input vector is quantised once per matrix-vector product to i16
//! and stored as packed pairs in the order `SXTB16` produces from a word of four weights
//! (`[x0, x2]`, `[x1, x3]`), so each 32-bit weight load feeds two `SXTB16` and two `SMLAD`
//! (two MACs each), and several rows share every activation load. [`matvec_i8_asm`] (two
//! rows, asm inner loop, ~1.55 instructions per MAC) and [`matvec_i4_asm`] (~1.87) are the
//! ones below 2; the Rust-intrinsics versions spill registers. Figures: `docs/mcu.md`.

/// `out[r] = sum_c w[r, c] * x[c]` in f32, plain loops (what the compiler makes of them).
pub fn matvec_f32_plain(w: &[f32], x: &[f32], out: &mut [f32]) {
    let cols = x.len();
    for (o, row) in out.iter_mut().zip(w.chunks_exact(cols)) {
        let mut acc = 0.0f32;
        for (a, b) in row.iter().zip(x) {
            acc += a * b;
        }
        *o = acc;
    }
}

/// f32, four rows at a time sharing each input load, fused multiply-adds.
pub fn matvec_f32_rows4(w: &[f32], x: &[f32], out: &mut [f32]) {
    let cols = x.len();
    for (o, rows) in out.chunks_exact_mut(4).zip(w.chunks_exact(4 * cols)) {
        let (r0, rest) = rows.split_at(cols);
        let (r1, rest) = rest.split_at(cols);
        let (r2, r3) = rest.split_at(cols);
        let (mut a0, mut a1, mut a2, mut a3) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        for c in 0..cols {
            let xv = x[c];
            a0 = fma(r0[c], xv, a0);
            a1 = fma(r1[c], xv, a1);
            a2 = fma(r2[c], xv, a2);
            a3 = fma(r3[c], xv, a3);
        }
        o.copy_from_slice(&[a0, a1, a2, a3]);
    }
}

/// int8 weights times int8 inputs, i32 accumulation, plain loops.
pub fn matvec_i8_plain(w: &[i8], x: &[i8], out: &mut [i32]) {
    let cols = x.len();
    for (o, row) in out.iter_mut().zip(w.chunks_exact(cols)) {
        let mut acc = 0i32;
        for (a, b) in row.iter().zip(x) {
            acc += i32::from(*a) * i32::from(*b);
        }
        *o = acc;
    }
}

/// Packs i16 inputs for [`matvec_i8_smlad`]: per group of four `[x0, x2]`, `[x1, x3]`.
pub fn pack_x_i16(x: &[i16], packed: &mut [u32]) {
    for (p, g) in packed.chunks_exact_mut(2).zip(x.chunks_exact(4)) {
        p[0] = (g[0] as u16 as u32) | ((g[2] as u16 as u32) << 16);
        p[1] = (g[1] as u16 as u32) | ((g[3] as u16 as u32) << 16);
    }
}

/// `acc + a * b` as one fused `VFMA.F32` (core has no `mul_add` without std).
#[inline(always)]
fn fma(a: f32, b: f32, acc: f32) -> f32 {
    let mut r = acc;
    // SAFETY: register-only FPU instruction.
    unsafe {
        core::arch::asm!("vfma.f32 {r}, {a}, {b}", r = inout(sreg) r, a = in(sreg) a,
            b = in(sreg) b, options(pure, nomem, nostack, preserves_flags));
    }
    r
}

#[inline(always)]
fn sxtb16(v: u32) -> u32 {
    let r: u32;
    // SAFETY: register-only DSP instruction (Armv7E-M), no memory or flags touched.
    unsafe {
        core::arch::asm!("sxtb16 {r}, {v}", r = lateout(reg) r, v = in(reg) v,
            options(pure, nomem, nostack, preserves_flags));
    }
    r
}

#[inline(always)]
fn sxtb16_ror8(v: u32) -> u32 {
    let r: u32;
    // SAFETY: as `sxtb16`.
    unsafe {
        core::arch::asm!("sxtb16 {r}, {v}, ror #8", r = lateout(reg) r, v = in(reg) v,
            options(pure, nomem, nostack, preserves_flags));
    }
    r
}

#[inline(always)]
fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: register-only DSP instruction; it may set the Q flag, which nothing reads.
    unsafe {
        core::arch::asm!("smlad {r}, {a}, {b}, {c}", r = lateout(reg) r, a = in(reg) a,
            b = in(reg) b, c = in(reg) acc, options(pure, nomem, nostack));
    }
    r
}

/// int8 weights (read four at a time as little-endian words) times packed i16 inputs from
/// [`pack_x_i16`], four rows per pass, `SMLAD` dual 16-bit MACs into i32.
///
/// Overflow: `|w| <= 127`, so `|x| <= 2^31 / (127 * cols)` keeps every partial sum exact
/// (for `cols = 11520`: `|x| <= 1467`; the caller quantises with that bound or splits
/// `cols` into chunks).
pub fn matvec_i8_smlad(w: &[i8], xp: &[u32], out: &mut [i32]) {
    let cols = xp.len() * 2;
    let groups = cols / 4;
    for (o, rows) in out.chunks_exact_mut(4).zip(w.chunks_exact(4 * cols)) {
        let base = rows.as_ptr() as *const u8;
        let (mut a0, mut a1, mut a2, mut a3) = (0i32, 0i32, 0i32, 0i32);
        for g in 0..groups {
            let x02 = xp[2 * g];
            let x13 = xp[2 * g + 1];
            // SAFETY: `rows` holds 4 * cols bytes and g * 4 + 3 < cols, so each unaligned
            // 4-byte read stays inside row r (Cortex-M7 supports unaligned LDR).
            let ld = |r: usize| unsafe {
                core::ptr::read_unaligned(base.add(r * cols + 4 * g) as *const u32)
            };
            let w0 = ld(0);
            a0 = smlad(sxtb16(w0), x02, a0);
            a0 = smlad(sxtb16_ror8(w0), x13, a0);
            let w1 = ld(1);
            a1 = smlad(sxtb16(w1), x02, a1);
            a1 = smlad(sxtb16_ror8(w1), x13, a1);
            let w2 = ld(2);
            a2 = smlad(sxtb16(w2), x02, a2);
            a2 = smlad(sxtb16_ror8(w2), x13, a2);
            let w3 = ld(3);
            a3 = smlad(sxtb16(w3), x02, a3);
            a3 = smlad(sxtb16_ror8(w3), x13, a3);
        }
        o.copy_from_slice(&[a0, a1, a2, a3]);
    }
}

/// int4 weights, two per byte (low nibble first), times packed i16 inputs, four rows per
/// pass. A word holds eight weights; masking the nibbles into the high half of each byte
/// (`w & 0xF0F0F0F0`, `(w << 4) & 0xF0F0F0F0`) makes `SXTB16` yield `16 * w`, so the
/// result is `16 * sum` (fold the 16 into the scale). Inputs per eight columns, as four
/// words of i16 pairs: `(x0, x4) (x2, x6) (x1, x5) (x3, x7)`.
pub fn matvec_i4_smlad(w: &[u8], xp: &[u32], out: &mut [i32]) {
    let cols = xp.len() * 2;
    let row_bytes = cols / 2;
    let groups = cols / 8;
    for (o, rows) in out.chunks_exact_mut(4).zip(w.chunks_exact(4 * row_bytes)) {
        let base = rows.as_ptr();
        let mut acc = [0i32; 4];
        for g in 0..groups {
            let x = &xp[4 * g..4 * g + 4];
            for (r, a) in acc.iter_mut().enumerate() {
                // SAFETY: g * 4 + 3 < row_bytes, inside row r.
                let wv = unsafe {
                    core::ptr::read_unaligned(base.add(r * row_bytes + 4 * g) as *const u32)
                };
                let lo = (wv << 4) & 0xF0F0_F0F0;
                let hi = wv & 0xF0F0_F0F0;
                let mut s = smlad(sxtb16(lo), x[0], *a);
                s = smlad(sxtb16_ror8(lo), x[1], s);
                s = smlad(sxtb16(hi), x[2], s);
                *a = smlad(sxtb16_ror8(hi), x[3], s);
            }
        }
        o.copy_from_slice(&acc);
    }
}

/// The same product as [`matvec_i8_smlad`], inner loop in assembly: two rows per pass,
/// eight columns per iteration (2 `LDRD` inputs, 4 `LDR` weights, 8 `SXTB16`, 8 `SMLAD`,
/// `SUBS`/`BNE`: 24 instructions for 16 MACs). `rows` even, `cols` a multiple of 8.
pub fn matvec_i8_asm(w: &[i8], xp: &[u32], out: &mut [i32]) {
    let cols = xp.len() * 2;
    assert!(
        cols.is_multiple_of(8)
            && cols > 0
            && w.len() >= out.len() * cols
            && out.len().is_multiple_of(2)
    );
    for (o, rows) in out.chunks_exact_mut(2).zip(w.chunks_exact(2 * cols)) {
        let (mut a0, mut a1) = (0i32, 0i32);
        // SAFETY: the loop runs cols / 8 times; each iteration reads 16 bytes of xp (which
        // holds cols * 2 bytes) and 8 bytes of each of the two rows (cols bytes each), so
        // every access stays inside its slice. Unaligned LDR is fine on the M7; xp is
        // 4-aligned (u32) as LDRD needs.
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
                xp = inout(reg) xp.as_ptr() => _,
                p0 = inout(reg) rows.as_ptr() => _,
                p1 = inout(reg) rows.as_ptr().add(cols) => _,
                n = inout(reg) cols / 8 => _,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                x0 = out(reg) _,
                x1 = out(reg) _,
                w = out(reg) _,
                t = out(reg) _,
                options(nostack, readonly),
            );
        }
        o[0] = a0;
        o[1] = a1;
    }
}

/// int4 weights in groups of 32 inputs with one f32 scale each (the runtime's int4 layout:
/// two weights per byte, low nibble first, `scales[row * groups + g]`), times packed i16
/// inputs in the order of [`matvec_i4_smlad`]; two rows per pass, one group of 32 columns
/// per assembly block (4 x: 2 `LDR`, 2 `LDRD`, 3 masks, 8 `SXTB16`, 8 `SMLAD`), the f32
/// scale applied per group. Returns `sum_g scale_g * 16 * dot_g` like the plain twin.
pub fn matvec_i4_asm(w: &[u8], scales: &[f32], xp: &[u32], out: &mut [f32]) {
    let cols = xp.len() * 2;
    let groups = cols / 32;
    let row_bytes = cols / 2;
    assert!(
        cols.is_multiple_of(32)
            && w.len() >= out.len() * row_bytes
            && scales.len() >= out.len() * groups
            && out.len().is_multiple_of(2)
    );
    for (r, o) in out.chunks_exact_mut(2).enumerate() {
        let (mut y0, mut y1) = (0.0f32, 0.0f32);
        let row0 = &w[2 * r * row_bytes..];
        let row1 = &w[(2 * r + 1) * row_bytes..];
        for g in 0..groups {
            let (mut a0, mut a1) = (0i32, 0i32);
            // SAFETY: reads 16 bytes of each row at 16 * g (< row_bytes) and 64 bytes of xp
            // at 64 * g (xp holds 4 * cols bytes = 128 * groups); pointers are only read.
            unsafe {
                core::arch::asm!(
                    ".rept 4",
                    "ldr {w0}, [{p0}], #4",
                    "ldr {w1}, [{p1}], #4",
                    "ldrd {x0}, {x1}, [{xp}], #8",
                    "lsl {t}, {w0}, #4",
                    "and {t}, {t}, #0xF0F0F0F0",
                    "sxtb16 {u}, {t}",
                    "smlad {a0}, {u}, {x0}, {a0}",
                    "sxtb16 {u}, {t}, ror #8",
                    "smlad {a0}, {u}, {x1}, {a0}",
                    "lsl {t}, {w1}, #4",
                    "and {t}, {t}, #0xF0F0F0F0",
                    "sxtb16 {u}, {t}",
                    "smlad {a1}, {u}, {x0}, {a1}",
                    "sxtb16 {u}, {t}, ror #8",
                    "smlad {a1}, {u}, {x1}, {a1}",
                    "ldrd {x0}, {x1}, [{xp}], #8",
                    "and {t}, {w0}, #0xF0F0F0F0",
                    "sxtb16 {u}, {t}",
                    "smlad {a0}, {u}, {x0}, {a0}",
                    "sxtb16 {u}, {t}, ror #8",
                    "smlad {a0}, {u}, {x1}, {a0}",
                    "and {t}, {w1}, #0xF0F0F0F0",
                    "sxtb16 {u}, {t}",
                    "smlad {a1}, {u}, {x0}, {a1}",
                    "sxtb16 {u}, {t}, ror #8",
                    "smlad {a1}, {u}, {x1}, {a1}",
                    ".endr",
                    p0 = inout(reg) row0.as_ptr().add(16 * g) => _,
                    p1 = inout(reg) row1.as_ptr().add(16 * g) => _,
                    xp = inout(reg) xp.as_ptr().add(16 * g) => _,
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
            y0 += a0 as f32 * scales[2 * r * groups + g];
            y1 += a1 as f32 * scales[(2 * r + 1) * groups + g];
        }
        o[0] = y0;
        o[1] = y1;
    }
}
