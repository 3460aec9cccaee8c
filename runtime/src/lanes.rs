//! The f32 dot product, in the one summation order every f32 kernel uses.
//!
//! Lane `l` of 16 accumulates `fma(w[c], x[c], acc)` over the columns `c = l (mod 16)` of
//! the whole blocks of 16, the lanes are added `l + 8`, then `l + 4`, then `l + 2`, then
//! `l + 1`, and the last `cols % 16` columns are fused-multiply-added onto that sum in order.
//! The AVX2 and NEON kernels compute exactly this with SIMD registers, the Cortex-M FPU
//! with sixteen single-precision accumulators (`VFMA.F32`), and everything else with the
//! plain loop below. A fused multiply-add rounds once wherever it runs, so every target
//! gives the same bits: a model with f32 layers (the exporter keeps `enc.conv0` in f32)
//! steps identically on the MCU, on x86-64 and on ARM64.

/// `sum w[i] x[i]` over `min(w.len(), x.len())` values, in the module's order.
#[inline]
pub fn dot_f32(w: &[f32], x: &[f32]) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        fpu::dot(w, x)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        dot_f32_loop(w, x)
    }
}

/// [`dot_f32`] written as plain Rust (the statement of the order; the Cortex-M build checks
/// its assembly against it).
#[cfg_attr(all(target_arch = "arm", target_abi = "eabihf"), allow(dead_code))]
pub fn dot_f32_loop(w: &[f32], x: &[f32]) -> f32 {
    let n = w.len().min(x.len());
    let (w, x) = (w.get(..n).unwrap_or(&[]), x.get(..n).unwrap_or(&[]));
    let mut a = [0.0f32; 16];
    let (wb, xb) = (w.chunks_exact(16), x.chunks_exact(16));
    let (wt, xt) = (wb.remainder(), xb.remainder());
    for (wc, xc) in wb.zip(xb) {
        for ((acc, &wv), &xv) in a.iter_mut().zip(wc).zip(xc) {
            *acc = fma(wv, xv, *acc);
        }
    }
    let mut s = [0.0f32; 8];
    let (lo, hi) = a.split_at(8);
    for ((o, &l), &h) in s.iter_mut().zip(lo).zip(hi) {
        *o = l + h;
    }
    let mut t = [0.0f32; 4];
    let (lo, hi) = s.split_at(4);
    for ((o, &l), &h) in t.iter_mut().zip(lo).zip(hi) {
        *o = l + h;
    }
    let [t0, t1, t2, t3] = t;
    let mut acc = (t0 + t2) + (t1 + t3);
    for (&wv, &xv) in wt.iter().zip(xt) {
        acc = fma(wv, xv, acc);
    }
    acc
}

/// `y = W x + b` with `W` row-major `y.len() x x.len()`, each row by [`dot_f32`], the bias
/// added last. Returns `false` (nothing written) when the shapes disagree.
pub fn matvec_f32(w: &[f32], x: &[f32], b: &[f32], y: &mut [f32]) -> bool {
    let cols = x.len();
    if b.len() != y.len() || w.len() != y.len() * cols {
        return false;
    }
    if cols == 0 {
        // `chunks_exact(0)` would panic; every dot product is +0.
        for (o, &bv) in y.iter_mut().zip(b) {
            *o = 0.0 + bv;
        }
        return true;
    }
    for ((o, row), &bv) in y.iter_mut().zip(w.chunks_exact(cols)).zip(b) {
        *o = dot_f32(row, x) + bv;
    }
    true
}

/// Fused multiply-add, one rounding: the hardware instruction where the build has it,
/// libm's exact software version otherwise.
#[inline(always)]
#[cfg_attr(all(target_arch = "arm", target_abi = "eabihf"), allow(dead_code))]
fn fma(a: f32, b: f32, c: f32) -> f32 {
    #[cfg(any(feature = "std", test))]
    {
        a.mul_add(b, c)
    }
    #[cfg(not(any(feature = "std", test)))]
    {
        libm::fmaf(a, b, c)
    }
}

/// The Cortex-M4F / M7 single-precision FPU (`VFMA.F32`, VFPv4 and later).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
mod fpu {
    /// [`super::dot_f32_loop`] in assembly: 16 accumulators in `s16`-`s31`, 8 weights and 8
    /// inputs per `VLDMIA`, the same reduction tree and tail.
    pub fn dot(w: &[f32], x: &[f32]) -> f32 {
        let n = w.len().min(x.len());
        let out: u32;
        // SAFETY: reads `16 * (n / 16) + n % 16 = n` values from each slice, all inside
        // both. The FPU registers cannot be named as operands on this target, so the block
        // saves every one it uses on the stack and restores it before it ends.
        unsafe {
            core::arch::asm!(
                "vpush {{s16-s31}}",
                "vpush {{s0-s15}}",
                "vmov s16, {zero}",
                // No whole block: the tree of zeros is +0 already (s16), only the tail runs.
                "cmp {blocks}, #0",
                "beq 2f",
                "vmov.f32 s17, s16",
                "vmov.f32 s18, s16",
                "vmov.f32 s19, s16",
                "vmov.f32 s20, s16",
                "vmov.f32 s21, s16",
                "vmov.f32 s22, s16",
                "vmov.f32 s23, s16",
                "vmov.f32 s24, s16",
                "vmov.f32 s25, s16",
                "vmov.f32 s26, s16",
                "vmov.f32 s27, s16",
                "vmov.f32 s28, s16",
                "vmov.f32 s29, s16",
                "vmov.f32 s30, s16",
                "vmov.f32 s31, s16",
                "1:",
                "vldmia {w}!, {{s0-s7}}",
                "vldmia {x}!, {{s8-s15}}",
                "vfma.f32 s16, s0, s8",
                "vfma.f32 s17, s1, s9",
                "vfma.f32 s18, s2, s10",
                "vfma.f32 s19, s3, s11",
                "vfma.f32 s20, s4, s12",
                "vfma.f32 s21, s5, s13",
                "vfma.f32 s22, s6, s14",
                "vfma.f32 s23, s7, s15",
                "vldmia {w}!, {{s0-s7}}",
                "vldmia {x}!, {{s8-s15}}",
                "vfma.f32 s24, s0, s8",
                "vfma.f32 s25, s1, s9",
                "vfma.f32 s26, s2, s10",
                "vfma.f32 s27, s3, s11",
                "vfma.f32 s28, s4, s12",
                "vfma.f32 s29, s5, s13",
                "vfma.f32 s30, s6, s14",
                "vfma.f32 s31, s7, s15",
                "subs {blocks}, {blocks}, #1",
                "bne 1b",
                // Lanes l + 8, then l + 4, then (0 + 2) + (1 + 3).
                "vadd.f32 s16, s16, s24",
                "vadd.f32 s17, s17, s25",
                "vadd.f32 s18, s18, s26",
                "vadd.f32 s19, s19, s27",
                "vadd.f32 s20, s20, s28",
                "vadd.f32 s21, s21, s29",
                "vadd.f32 s22, s22, s30",
                "vadd.f32 s23, s23, s31",
                "vadd.f32 s16, s16, s20",
                "vadd.f32 s17, s17, s21",
                "vadd.f32 s18, s18, s22",
                "vadd.f32 s19, s19, s23",
                "vadd.f32 s16, s16, s18",
                "vadd.f32 s17, s17, s19",
                "vadd.f32 s16, s16, s17",
                "2:",
                "cmp {tail}, #0",
                "beq 4f",
                "3:",
                "vldmia {w}!, {{s0}}",
                "vldmia {x}!, {{s1}}",
                "vfma.f32 s16, s0, s1",
                "subs {tail}, {tail}, #1",
                "bne 3b",
                "4:",
                "vmov {out}, s16",
                "vpop {{s0-s15}}",
                "vpop {{s16-s31}}",
                w = inout(reg) w.as_ptr() => _,
                x = inout(reg) x.as_ptr() => _,
                blocks = inout(reg) n / 16 => _,
                tail = inout(reg) n % 16 => _,
                zero = in(reg) 0u32,
                out = lateout(reg) out,
            );
        }
        f32::from_bits(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matvec_is_the_row_dots_plus_bias() {
        let mut next = crate::lcg::lcg(5u32);
        let mut r = || {
            let s = next();
            (s >> 8) as f32 / (1u32 << 23) as f32 - 1.0
        };
        for (rows, cols) in [(3, 0), (2, 1), (4, 15), (5, 16), (3, 33), (2, 290)] {
            let w: Vec<f32> = (0..rows * cols).map(|_| r()).collect();
            let x: Vec<f32> = (0..cols).map(|_| r()).collect();
            let b: Vec<f32> = (0..rows).map(|_| r()).collect();
            let mut y = vec![f32::NAN; rows];
            assert!(matvec_f32(&w, &x, &b, &mut y));
            for (i, v) in y.iter().enumerate() {
                let row = &w[i * cols..(i + 1) * cols];
                // The order spelled out with indices.
                let n16 = cols / 16 * 16;
                let mut a = [0.0f32; 16];
                for c in 0..n16 {
                    a[c % 16] = libm::fmaf(row[c], x[c], a[c % 16]);
                }
                let s: [f32; 8] = core::array::from_fn(|i| a[i] + a[i + 8]);
                let t: [f32; 4] = core::array::from_fn(|i| s[i] + s[i + 4]);
                let mut acc = (t[0] + t[2]) + (t[1] + t[3]);
                for c in n16..cols {
                    acc = libm::fmaf(row[c], x[c], acc);
                }
                assert_eq!(
                    v.to_bits(),
                    (acc + b[i]).to_bits(),
                    "{rows} x {cols} row {i}"
                );
            }
            if rows * cols > 0 {
                let mut y = vec![7.0f32; rows];
                assert!(!matvec_f32(&w[1..], &x, &b, &mut y));
                assert!(y.iter().all(|&v| v == 7.0));
            }
        }
    }
}
