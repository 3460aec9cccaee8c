//! AArch64 matrix-vector kernels in Advanced SIMD (NEON), with `SDOT` where the CPU has
//! the dot-product extension ([`crate::Kernels::NeonDot`]).
//!
//! NEON is part of every AArch64 target Rust builds for, so the plain kernels need no run
//! time check; `SDOT` (not yet a stable Rust intrinsic) is written as inline assembly in
//! functions compiled with the `dotprod` target feature, called only when the
//! [`crate::Kernels`] of the policy say the CPU has it. Four rows share every input load.
//!
//! - f32: 16 lanes per row in four `FMLA` accumulators, the reduction tree and tail of
//!   `lanes::dot_f32` (bit-identical to it, and to the AVX2 kernel).
//! - int8, plain: per 16 columns and row `LD1`, `SMULL`, `SMLAL2` (two products per 16-bit
//!   lane, at most 2 * 128 * 127 = 32,512 in magnitude while the inputs stay in
//!   `[-127, 127]`, what `quant::quantize` produces), `SADALP` into 32-bit lanes. An input of
//!   -128 sends the matrix through a widening path (`SXTL` then `SMLAL` on 16-bit values).
//! - int8, `SDOT`: `LD1` and one `SDOT` per 16 columns and row.
//! - int4: `LD2` splits 32 inputs into even and odd columns once for all rows (a weight
//!   byte holds an even column in its low nibble and the next odd one in its high nibble);
//!   per row one `LD1` of 16 weight bytes. Plain: `SHL` + `SSHR` (low nibbles) and `SSHR`
//!   (high), then `SMULL`, `SMLAL2`, `SMLAL`, `SMLAL2` (four products of at most 8 * 128 per
//!   16-bit lane) and `SADALP`. `SDOT`: `SHL #4` and `AND #0xF0` put each nibble in the top
//!   half of its byte, i.e. `16 q` exactly, two `SDOT`s sum them, and the group's sum is
//!   shifted back by 4 (exact: every term is a multiple of 16).
//!
//! Integer sums are exact, so int8 and int4 give exactly the portable kernels' results;
//! per int4 group the f32 work is the reference's `y += sum as f32 * scale`, in group order.

use core::arch::aarch64::{
    int32x4_t, int8x16_t, vaddq_f32, vaddvq_s32, vandq_s8, vdupq_n_f32, vdupq_n_s32, vdupq_n_s8,
    vfmaq_f32, vget_high_f32, vget_low_f32, vget_low_s16, vget_low_s8, vgetq_lane_f32, vld1q_f32,
    vld1q_s8, vld2q_s8, vmlal_high_s16, vmlal_high_s8, vmlal_s16, vmlal_s8, vmovl_high_s8,
    vmovl_s8, vmull_s8, vpadalq_s16, vpadds_f32, vshlq_n_s8, vshrq_n_s8,
};

use crate::scales::{i4_layout, I4Layout, Scales};

/// Rows that share every input load.
const ROWS: usize = 4;

/// `SDOT` on 16 bytes: each 32-bit lane of `acc` gains the sum of four byte products.
///
/// # Safety
/// The CPU must have the dot-product extension.
#[inline(always)]
unsafe fn sdot(mut acc: int32x4_t, a: int8x16_t, b: int8x16_t) -> int32x4_t {
    // SAFETY: a register-only instruction; the caller vouches for the extension.
    unsafe {
        core::arch::asm!(
            ".arch_extension dotprod",
            "sdot {acc:v}.4s, {a:v}.16b, {b:v}.16b",
            acc = inout(vreg) acc,
            a = in(vreg) a,
            b = in(vreg) b,
            options(pure, nomem, nostack, preserves_flags),
        );
    }
    acc
}

/// Fused `acc + w * x` on one f32 (`FMADD`, the rounding `vfmaq_f32` does per lane).
#[inline(always)]
fn fma1(w: f32, x: f32, acc: f32) -> f32 {
    // SAFETY: register-only NEON arithmetic (NEON is always present on AArch64).
    unsafe { vgetq_lane_f32::<0>(vfmaq_f32(vdupq_n_f32(acc), vdupq_n_f32(w), vdupq_n_f32(x))) }
}

/// `y[r] = w_r . x + b[r]` for the row-major f32 matrix `w` (`y.len()` rows of `x.len()`
/// columns), summed in the order of `lanes::dot_f32`. Returns `false` (nothing
/// written) if `w` or `b` is too short.
pub fn matvec_f32(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) -> bool {
    let (rows, cols) = (y.len(), x.len());
    if w.len() < rows * cols || b.len() < rows {
        return false;
    }
    let (quads, rest) = y.split_at_mut(rows / ROWS * ROWS);
    for (i, o) in quads.chunks_exact_mut(ROWS).enumerate() {
        // SAFETY: rows ROWS * i .. ROWS * (i + 1) are inside `w` (checked above).
        let d = unsafe { rows_f32::<ROWS>(w.as_ptr().add(ROWS * i * cols), x) };
        for ((yo, dv), &bv) in o.iter_mut().zip(d).zip(b.get(ROWS * i..).unwrap_or(&[])) {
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

/// Dot products of `R` consecutive rows (of `x.len()` columns, starting at `w`) with `x`.
///
/// # Safety
/// `R * x.len()` readable f32 at `w`.
#[inline(always)]
unsafe fn rows_f32<const R: usize>(w: *const f32, x: &[f32]) -> [f32; R] {
    let cols = x.len();
    let xs = x.as_ptr();
    // SAFETY: every load reads columns c .. c + 16 <= cols of a row r < R (inside the
    // caller's `R * cols` values) or of `x`; register arithmetic otherwise.
    unsafe {
        let z = vdupq_n_f32(0.0);
        let mut a = [[z; 4]; R];
        let mut c = 0;
        while c + 16 <= cols {
            let xv = [
                vld1q_f32(xs.add(c)),
                vld1q_f32(xs.add(c + 4)),
                vld1q_f32(xs.add(c + 8)),
                vld1q_f32(xs.add(c + 12)),
            ];
            for (r, ar) in a.iter_mut().enumerate() {
                let p = w.add(r * cols + c);
                for (k, (ak, &xk)) in ar.iter_mut().zip(&xv).enumerate() {
                    *ak = vfmaq_f32(*ak, vld1q_f32(p.add(4 * k)), xk);
                }
            }
            c += 16;
        }
        let n16 = c;
        let mut out = [0.0f32; R];
        for (r, (o, [a0, a1, a2, a3])) in out.iter_mut().zip(a).enumerate() {
            // Lanes l + 8, then l + 4, then l + 2, then l + 1.
            let t = vaddq_f32(vaddq_f32(a0, a2), vaddq_f32(a1, a3));
            let u = core::arch::aarch64::vadd_f32(vget_low_f32(t), vget_high_f32(t));
            let mut acc = vpadds_f32(u);
            for cc in n16..cols {
                acc = fma1(*w.add(r * cols + cc), *xs.add(cc), acc);
            }
            *o = acc;
        }
        out
    }
}

/// `y[r] = (w_r . x) as f32` for the row-major int8 matrix `w` of `y.len()` rows and
/// `x.len()` columns, plain NEON. Returns `false` (nothing written) if `w` is too short.
pub fn matvec_i8(w: &[i8], x: &[i8], y: &mut [f32]) -> bool {
    if x.contains(&i8::MIN) {
        return matvec_i8_impl::<false, true>(w, x, y);
    }
    matvec_i8_impl::<false, false>(w, x, y)
}

/// [`matvec_i8`] through `SDOT`.
///
/// # Safety
/// The CPU must have the dot-product extension.
#[target_feature(enable = "dotprod")]
pub unsafe fn matvec_i8_dot(w: &[i8], x: &[i8], y: &mut [f32]) -> bool {
    matvec_i8_impl::<true, false>(w, x, y)
}

/// The int8 kernels: `DOT` through `SDOT` (only called so from [`matvec_i8_dot`]), else
/// `SMULL` pairs, or with `WIDE` 16-bit products for inputs that may hold -128.
#[inline(always)]
fn matvec_i8_impl<const DOT: bool, const WIDE: bool>(w: &[i8], x: &[i8], y: &mut [f32]) -> bool {
    let (rows, cols) = (y.len(), x.len());
    if w.len() < rows * cols {
        return false;
    }
    let (quads, rest) = y.split_at_mut(rows / ROWS * ROWS);
    for (i, o) in quads.chunks_exact_mut(ROWS).enumerate() {
        // SAFETY: rows ROWS * i .. ROWS * (i + 1) are inside `w`; `DOT` only from a caller
        // that vouches for `SDOT`.
        let d = unsafe { rows_i8::<ROWS, DOT, WIDE>(w.as_ptr().add(ROWS * i * cols), x) };
        for (yo, dv) in o.iter_mut().zip(d) {
            *yo = dv as f32;
        }
    }
    let done = rows / ROWS * ROWS;
    for (r, yo) in rest.iter_mut().enumerate() {
        // SAFETY: as above, for row done + r < rows.
        let [d] = unsafe { rows_i8::<1, DOT, WIDE>(w.as_ptr().add((done + r) * cols), x) };
        *yo = d as f32;
    }
    true
}

/// Integer dot products of `R` consecutive int8 rows (of `x.len()` columns, at `w`) with `x`.
///
/// # Safety
/// `R * x.len()` readable bytes at `w`; with `DOT` the CPU must have `SDOT`; without `WIDE`
/// no input may be -128.
#[inline(always)]
unsafe fn rows_i8<const R: usize, const DOT: bool, const WIDE: bool>(
    w: *const i8,
    x: &[i8],
) -> [i32; R] {
    let cols = x.len();
    let xs = x.as_ptr();
    // SAFETY: every load reads columns c .. c + 16 <= cols of a row r < R or of `x`.
    unsafe {
        let mut acc = [vdupq_n_s32(0); R];
        let mut c = 0;
        while c + 16 <= cols {
            let xv = vld1q_s8(xs.add(c));
            for (r, a) in acc.iter_mut().enumerate() {
                let wv = vld1q_s8(w.add(r * cols + c));
                if DOT {
                    *a = sdot(*a, wv, xv);
                } else if WIDE {
                    let (wl, wh) = (vmovl_s8(vget_low_s8(wv)), vmovl_high_s8(wv));
                    let (xl, xh) = (vmovl_s8(vget_low_s8(xv)), vmovl_high_s8(xv));
                    let mut s = vmlal_s16(*a, vget_low_s16(wl), vget_low_s16(xl));
                    s = vmlal_high_s16(s, wl, xl);
                    s = vmlal_s16(s, vget_low_s16(wh), vget_low_s16(xh));
                    *a = vmlal_high_s16(s, wh, xh);
                } else {
                    let p = vmull_s8(vget_low_s8(wv), vget_low_s8(xv));
                    *a = vpadalq_s16(*a, vmlal_high_s8(p, wv, xv));
                }
            }
            c += 16;
        }
        let n16 = c;
        let mut out = [0i32; R];
        for (r, (o, a)) in out.iter_mut().zip(acc).enumerate() {
            let mut s = vaddvq_s32(a);
            for cc in n16..cols {
                s = s.wrapping_add(*w.add(r * cols + cc) as i32 * *xs.add(cc) as i32);
            }
            *o = s;
        }
        out
    }
}

/// `y[r] = sum_g scale(r, g) * (w_r . x over group g)` for a grouped int4 matrix (`y.len()`
/// rows of `x.len()` columns, each row `ceil(cols / group)` groups of `group / 2` bytes,
/// two's complement nibbles, low nibble first), plain NEON or (`dot`) `SDOT`. Needs
/// `group` a positive multiple of 32; returns `false` (nothing written) otherwise or if
/// `q` or `scales` is too short.
///
/// # Safety
/// With `dot`, the CPU must have the dot-product extension.
pub unsafe fn matvec_i4(
    q: &[u8],
    scales: Scales<'_>,
    group: usize,
    x: &[i8],
    y: &mut [f32],
    dot: bool,
) -> bool {
    if dot {
        // SAFETY: the caller vouches for `SDOT`.
        unsafe { matvec_i4_dot(q, scales, group, x, y) }
    } else {
        matvec_i4_impl::<false>(q, scales, group, x, y)
    }
}

#[target_feature(enable = "dotprod")]
unsafe fn matvec_i4_dot(
    q: &[u8],
    scales: Scales<'_>,
    group: usize,
    x: &[i8],
    y: &mut [f32],
) -> bool {
    matvec_i4_impl::<true>(q, scales, group, x, y)
}

#[inline(always)]
fn matvec_i4_impl<const DOT: bool>(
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
        // SAFETY: rows ROWS * i .. ROWS * (i + 1) and their scales exist (checked above);
        // `DOT` only from a caller that vouches for `SDOT`.
        let d = unsafe { rows_i4::<ROWS, DOT>(q.as_ptr(), ROWS * i, &shape, scales, x) };
        o.copy_from_slice(&d);
    }
    let done = rows / ROWS * ROWS;
    for (r, yo) in rest.iter_mut().enumerate() {
        // SAFETY: as above, for row done + r < rows.
        let [d] = unsafe { rows_i4::<1, DOT>(q.as_ptr(), done + r, &shape, scales, x) };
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
/// Those rows' `row_bytes` bytes at `q` and `groups` scales each must exist; with `DOT` the
/// CPU must have `SDOT`.
#[inline(always)]
unsafe fn rows_i4<const R: usize, const DOT: bool>(
    q: *const u8,
    first: usize,
    s: &I4Shape,
    scales: Scales<'_>,
    x: &[i8],
) -> [f32; R] {
    let cols = x.len();
    let mut out = [0.0f32; R];
    // A zero-padded copy of a last partial block of 32 inputs.
    let mut pad = [0i8; 32];
    // SAFETY: weight loads read bytes c / 2 .. c / 2 + 16 of a row, with c < cols a block
    // start inside the row's groups * group columns (row_bytes = groups * group / 2 bytes);
    // input loads read x[c .. c + 32] with c + 32 <= cols, or the local `pad`.
    unsafe {
        let hi_mask = vdupq_n_s8(0xF0u8 as i8);
        for g in 0..s.groups {
            let mut acc = [vdupq_n_s32(0); R];
            let start = g * s.group;
            let end = (start + s.group).min(cols);
            let mut c = start;
            while c < end {
                let xx = if c + 32 <= cols {
                    vld2q_s8(x.as_ptr().add(c))
                } else {
                    let tail = x.get(c..).unwrap_or(&[]);
                    for (p, &v) in pad.iter_mut().zip(tail) {
                        *p = v;
                    }
                    vld2q_s8(pad.as_ptr())
                };
                let (xe, xo) = (xx.0, xx.1);
                for (r, a) in acc.iter_mut().enumerate() {
                    let b = vld1q_s8(q.add((first + r) * s.row_bytes + c / 2).cast::<i8>());
                    if DOT {
                        let lo = vshlq_n_s8::<4>(b);
                        let hi = vandq_s8(b, hi_mask);
                        *a = sdot(sdot(*a, lo, xe), hi, xo);
                    } else {
                        let lo = vshrq_n_s8::<4>(vshlq_n_s8::<4>(b));
                        let hi = vshrq_n_s8::<4>(b);
                        let mut p = vmull_s8(vget_low_s8(lo), vget_low_s8(xe));
                        p = vmlal_high_s8(p, lo, xe);
                        p = vmlal_s8(p, vget_low_s8(hi), vget_low_s8(xo));
                        p = vmlal_high_s8(p, hi, xo);
                        *a = vpadalq_s16(*a, p);
                    }
                }
                c += 32;
            }
            for (r, (o, a)) in out.iter_mut().zip(acc).enumerate() {
                let sum = if DOT {
                    vaddvq_s32(a) >> 4
                } else {
                    vaddvq_s32(a)
                };
                *o += sum as f32 * scales.get((first + r) * s.groups + g);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use crate::kernels::Kernels;

    #[test]
    fn f32_equals_lane_reference() {
        crate::kernels::check_matvec_f32(&|w, x, b, y| super::matvec_f32(w, x, b, y));
    }

    #[test]
    fn int8_equals_plain_dot() {
        let shapes = [
            (1, 5),
            (4, 16),
            (5, 34),
            (7, 160),
            (8, 11520),
            (3, 0),
            (6, 127),
        ];
        // SAFETY: plain NEON is always present on AArch64.
        unsafe { crate::kernels::check_matvec_i8(super::matvec_i8, &shapes) };
        if Kernels::NeonDot.supported() {
            // SAFETY: SDOT checked just above.
            unsafe { crate::kernels::check_matvec_i8(super::matvec_i8_dot, &shapes) };
        }
    }

    #[test]
    fn int4_equals_plain() {
        // SAFETY: plain NEON is always present; SDOT only where detected.
        crate::kernels::check_matvec_i4(&|q, s, g, x, y| unsafe {
            super::matvec_i4(q, s, g, x, y, false)
        });
        if Kernels::NeonDot.supported() {
            crate::kernels::check_matvec_i4(&|q, s, g, x, y| unsafe {
                super::matvec_i4(q, s, g, x, y, true)
            });
        }
    }
}
