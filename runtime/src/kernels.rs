//! Which matrix-vector kernels a [`crate::Policy`] runs, chosen once when it is created.
//!
//! Every choice computes the same integer sums (int8, int4) and sums f32 in one fixed order
//! (16 lanes per row, fused multiply-adds, one reduction tree: `lanes::dot_f32`), so every
//! precision gives bit-identical steps whatever the CPU: x86-64, AArch64 and the Cortex-M.

/// A family of matrix-vector kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Kernels {
    /// Plain Rust loops (on 32-bit ARM: the Cortex-M DSP and FPU assembly).
    Portable,
    /// x86-64 AVX2 and FMA: f32, int8 (`VPMADDUBSW`) and int4 (nibble unpack).
    Avx2,
    /// x86-64 AVX-512 VNNI for int8 and int4 (`VPDPBUSD`), AVX2 and FMA for the rest.
    Avx512Vnni,
    /// AArch64 Advanced SIMD (NEON) without the dot-product instructions (Cortex-A72 class
    /// cores such as the Raspberry Pi 4): int8 through `SMULL` / `SMLAL2` / `SADALP`.
    Neon,
    /// AArch64 NEON with `SDOT` (FEAT_DotProd: Cortex-A55 / A76 and later, Neoverse).
    NeonDot,
}

impl Kernels {
    /// The fastest kernels this CPU runs. x86-64 needs the `std` feature to ask the CPU
    /// (else [`Kernels::Portable`]); AArch64 always has NEON, and `SDOT` is detected at run
    /// time with `std`, or assumed when the build enables the `dotprod` target feature.
    pub fn detect() -> Kernels {
        let all = [
            Kernels::Avx512Vnni,
            Kernels::Avx2,
            Kernels::NeonDot,
            Kernels::Neon,
        ];
        all.into_iter()
            .find(|k| k.supported())
            .unwrap_or(Kernels::Portable)
    }

    /// Whether this CPU (and this build) can run these kernels.
    pub fn supported(self) -> bool {
        match self {
            Kernels::Portable => true,
            Kernels::Avx2 => avx2_fma(),
            Kernels::Avx512Vnni => avx2_fma() && vnni(),
            Kernels::Neon => cfg!(target_arch = "aarch64"),
            Kernels::NeonDot => dotprod(),
        }
    }
}

/// A policy's kernels as its layers receive them (checked [`Kernels::supported`] when made).
/// Zero-sized on targets without SIMD kernels (the Cortex-M), so threading it through every
/// layer call costs no instruction there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Choice {
    #[cfg(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64"))]
    k: Kernels,
}

impl Choice {
    /// `k` if this CPU runs it, else [`Kernels::Portable`].
    pub(crate) fn new(k: Kernels) -> Choice {
        let k = if k.supported() { k } else { Kernels::Portable };
        #[cfg(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64"))]
        return Choice { k };
        #[cfg(not(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64")))]
        {
            let _ = k;
            Choice {}
        }
    }

    /// The kernels (always supported on this CPU).
    #[inline(always)]
    pub(crate) fn get(self) -> Kernels {
        #[cfg(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64"))]
        return self.k;
        #[cfg(not(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64")))]
        Kernels::Portable
    }
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
fn avx2_fma() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

#[cfg(not(all(feature = "std", target_arch = "x86_64")))]
fn avx2_fma() -> bool {
    false
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
fn vnni() -> bool {
    crate::vnni::supported()
}

#[cfg(not(all(feature = "std", target_arch = "x86_64")))]
fn vnni() -> bool {
    false
}

#[cfg(all(feature = "std", target_arch = "aarch64"))]
fn dotprod() -> bool {
    std::arch::is_aarch64_feature_detected!("dotprod")
}

#[cfg(not(all(feature = "std", target_arch = "aarch64")))]
fn dotprod() -> bool {
    cfg!(all(target_arch = "aarch64", target_feature = "dotprod"))
}

/// An f32 matrix-vector kernel under test: `(w, x, b, y) -> done`.
#[cfg(test)]
pub(crate) type F32Kernel<'k> = dyn Fn(&[f32], &[f32], &[f32], &mut [f32]) -> bool + 'k;

/// A grouped int4 matrix-vector kernel under test: `(q, scales, group, x, y) -> done`.
#[cfg(test)]
pub(crate) type I4Kernel<'k> =
    dyn Fn(&[u8], crate::scales::Scales<'_>, usize, &[i8], &mut [f32]) -> bool + 'k;

/// Checks an f32 matrix-vector kernel (`y = W x + b`) against `lanes::dot_f32_loop` plus the
/// bias, exactly, on random shapes (rows not a multiple of 4, columns not of 16, 5-column
/// conv windows, the paper's widest layer).
#[cfg(test)]
pub(crate) fn check_matvec_f32(kernel: &F32Kernel<'_>) {
    let mut next = crate::lcg::lcg(23u32);
    let mut r = || {
        let s = next();
        (s >> 8) as f32 / (1u32 << 23) as f32 - 1.0
    };
    let shapes = [
        (1, 5),
        (32, 5),
        (4, 16),
        (5, 34),
        (7, 160),
        (8, 11520),
        (3, 0),
        (6, 17),
    ];
    for (rows, cols) in shapes {
        let w: Vec<f32> = (0..rows * cols).map(|_| r()).collect();
        let x: Vec<f32> = (0..cols).map(|_| r()).collect();
        let b: Vec<f32> = (0..rows).map(|_| r()).collect();
        let mut y = vec![f32::NAN; rows];
        assert!(kernel(&w, &x, &b, &mut y), "{rows} x {cols}");
        for (i, yv) in y.iter().enumerate() {
            let want = crate::lanes::dot_f32_loop(&w[i * cols..(i + 1) * cols], &x) + b[i];
            assert_eq!(yv.to_bits(), want.to_bits(), "{rows} x {cols} row {i}");
        }
        // Too few weights: refused, output untouched.
        if rows * cols > 0 {
            let mut y = vec![7.0f32; rows];
            assert!(!kernel(&w[1..], &x, &b, &mut y));
            assert!(y.iter().all(|&v| v == 7.0));
        }
    }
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
    let mut next = crate::lcg::lcg(17u32);
    let mut r = || {
        let s = next();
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

/// Checks a grouped int4 matrix-vector kernel against a plain per-element loop (integer
/// sum per group, then `y += sum as f32 * scale` in group order), exactly: odd and even row
/// counts, groups of 32, 64 and 128, partial last groups and blocks, every nibble value,
/// inputs of -128 and 127, f32 and f16 scales, and refusals of short weights or scales.
#[cfg(test)]
pub(crate) fn check_matvec_i4(kernel: &I4Kernel<'_>) {
    check_matvec_i4_shapes(kernel, I4_SHAPES);
}

/// The `(rows, cols, group)` shapes of [`check_matvec_i4`].
#[cfg(test)]
const I4_SHAPES: &[(usize, usize, usize)] = &[
    (1, 32, 32),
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
    (9, 11520, 64),
    (4, 300, 128),
    // Whole and partial tiles of 16 rows (the AVX-512 kernel), blocks of 128 columns
    // with one to three blocks of 32 left over.
    (16, 128, 32),
    (17, 160, 32),
    (20, 192, 64),
    (33, 129, 64),
    (18, 416, 128),
];

/// [`check_matvec_i4`] on the given `(rows, cols, group)` shapes.
#[cfg(test)]
pub(crate) fn check_matvec_i4_shapes(kernel: &I4Kernel<'_>, shapes: &[(usize, usize, usize)]) {
    use crate::scales::Scales;
    let mut next = crate::lcg::lcg(5u32);
    let mut r = || {
        let s = next();
        s >> 8
    };
    for &(rows, cols, group) in shapes {
        let groups = cols.div_ceil(group);
        let row_bytes = groups * group / 2;
        let w: Vec<u8> = (0..rows * row_bytes).map(|_| r() as u8).collect();
        let mut x: Vec<i8> = (0..cols).map(|_| (r() % 256) as u8 as i8).collect();
        x[0] = -128;
        x[cols - 1] = 127;
        let s32: Vec<f32> = (0..rows * groups)
            .map(|_| 0.01 + (r() % 100) as f32 * 1e-3)
            .collect();
        let s16: Vec<u16> = s32.iter().map(|&v| crate::half::f32_to_f16(v)).collect();
        for scales in [Scales::F32(&s32), Scales::F16(&s16)] {
            let nib = |b: u8, hi: bool| -> i32 {
                let v = if hi { b >> 4 } else { b & 0xF };
                ((v << 4) as i8 >> 4) as i32
            };
            let mut want = vec![0.0f32; rows];
            for (ro, yw) in want.iter_mut().enumerate() {
                for g in 0..groups {
                    let mut acc = 0i32;
                    for c in g * group..((g + 1) * group).min(cols) {
                        acc += nib(w[ro * row_bytes + c / 2], c % 2 == 1) * x[c] as i32;
                    }
                    *yw += acc as f32 * scales.get(ro * groups + g);
                }
            }
            let mut got = vec![f32::NAN; rows];
            assert!(
                kernel(&w, scales, group, &x, &mut got),
                "{rows} x {cols} / {group}"
            );
            assert_eq!(got, want, "{rows} x {cols}, groups of {group}, {scales:?}");
            let mut none = vec![7.0f32; rows];
            assert!(!kernel(&w[1..], scales, group, &x, &mut none));
            assert!(!kernel(&w, scales, 48, &x, &mut none));
            assert!(none.iter().all(|&v| v == 7.0));
        }
        let mut none = vec![7.0f32; rows];
        assert!(!kernel(&w, Scales::F32(&s32[1..]), group, &x, &mut none));
        assert!(none.iter().all(|&v| v == 7.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detected_kernels_are_supported() {
        let k = Kernels::detect();
        assert!(k.supported());
        // scripts/aarch64-test names what each emulated CPU model must get.
        if let Ok(want) = std::env::var("VXS_EXPECT_KERNELS") {
            assert_eq!(format!("{k:?}"), want);
        }
        assert!(Kernels::Portable.supported());
        // A build for one architecture never claims the other's kernels.
        if cfg!(target_arch = "aarch64") {
            assert!(matches!(k, Kernels::Neon | Kernels::NeonDot));
            assert!(!Kernels::Avx2.supported());
        } else {
            assert!(!Kernels::Neon.supported() && !Kernels::NeonDot.supported());
        }
    }
}
