//! Scalar activations over libm, written so their work does not depend on the sign of `x`.

/// ELU with alpha 1. `expm1` is evaluated for every input so the cost is value-independent.
///
/// `max(expm1(min(x, 0)), x)` is ELU without a compare-and-select: for `x > 0` the first
/// term is 0, for `x <= 0` it is `e^x - 1 >= x`; a NaN `x` gives 0 (`min` and `max` return
/// the other operand). On the Cortex-M7 these are single `VMINNM` / `VMAXNM` instructions.
#[inline]
pub fn elu(x: f32) -> f32 {
    expm1_nonpos(x.min(0.0)).max(x)
}

/// `e^x - 1` for `x <= 0` (NaN and `x > 0` give values, but not meaningful ones: NaN gives
/// `e^-17.5 - 1`, i.e. -1), within
/// 2 ulp of the exact value (test `expm1_matches_libm`), branch-free so it vectorises on
/// the host and costs about half of libm's `expm1f` on the Cortex-M7.
///
/// `x = n ln2 + r` with `|r| <= ln2 / 2` (Cody-Waite split of ln 2), `expm1(r)` by its
/// degree-7 Taylor polynomial (truncation below 2e-8 relative), then
/// `expm1(x) = 2^n expm1(r) + (2^n - 1)`, which keeps full relative precision near 0
/// (`n = 0`). Below -17.5 the result is -1 in f32 anyway, so `x` is clamped there.
#[inline(always)]
pub fn expm1_nonpos(x: f32) -> f32 {
    use expm1_consts::{LN2_HI, LN2_LO, LOG2E, ROUND};
    // `max` then `min` (not `clamp`, whose NaN rule costs a compare and select on the M7).
    #[allow(clippy::manual_clamp)]
    let x = x.max(expm1_consts::LOW).min(0.0);
    let t = x * LOG2E + ROUND;
    let nf = t - ROUND;
    let r = (x - nf * LN2_HI) - nf * LN2_LO;
    use expm1_consts::{C2, C3, C4, C5, C6, C7};
    let c = C6 + r * C7;
    let c = C5 + r * c;
    let c = C4 + r * c;
    let c = C3 + r * c;
    let c = C2 + r * c;
    let p = r + (r * r) * c;
    // `t` is 1.5 * 2^23 + n with one unit per ulp, so its low mantissa bits hold n in two's
    // complement: integer ops only (an `nf as i32` cast saturates, which costs compares and
    // selects per element and keeps the host from vectorising). n is in [-26, 0], so 2^n is
    // a normal f32.
    let n = t.to_bits().wrapping_sub(ROUND.to_bits());
    let s = f32::from_bits(n.wrapping_add(127) << 23);
    s * p + (s - 1.0)
}

/// The constants of [`expm1_nonpos`] (shared with the AVX2 copy, `avx2::elu_inplace`).
pub(crate) mod expm1_consts {
    /// `log2(e)`.
    pub const LOG2E: f32 = core::f32::consts::LOG2_E;
    /// ln 2 split so that `n * LN2_HI` is exact for `|n| < 2^11`: 0.693145751953125.
    pub const LN2_HI: f32 = f32::from_bits(0x3f31_7200);
    /// The rest of ln 2: 1.4286068e-6.
    pub const LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
    /// Adding and subtracting 1.5 * 2^23 rounds to the nearest integer.
    pub const ROUND: f32 = 12_582_912.0;
    /// The Taylor coefficients of `expm1(r)`, highest first: `1/5040` down to `1/2`.
    pub const C7: f32 = 1.0 / 5040.0;
    /// `1/720`.
    pub const C6: f32 = 1.0 / 720.0;
    /// `1/120`.
    pub const C5: f32 = 1.0 / 120.0;
    /// `1/24`.
    pub const C4: f32 = 1.0 / 24.0;
    /// `1/6`.
    pub const C3: f32 = 1.0 / 6.0;
    /// `1/2`.
    pub const C2: f32 = 0.5;
    /// Below this `expm1` is -1 in f32: inputs are clamped here.
    pub const LOW: f32 = -17.5;
}

/// [`elu`] over a slice, one value at a time (the reference of the SIMD copies).
#[inline(always)]
pub(crate) fn elu_slice(xs: &mut [f32]) {
    for x in xs {
        *x = elu(*x);
    }
}

/// Hyperbolic tangent.
#[inline]
pub fn tanh(x: f32) -> f32 {
    libm::tanhf(x)
}

/// Logistic sigmoid, stable for large `|x|`.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    // 1 / (1 + e^-x) written through tanh: no overflow for any finite x.
    0.5 * (1.0 + libm::tanhf(0.5 * x))
}

/// `ln(1 + e^x)` in the overflow-free form `max(x, 0) + ln(1 + e^-|x|)`.
#[inline]
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + libm::log1pf(libm::expf(-x.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite f32 of the same sign.
    fn ulps(a: f32, b: f32) -> u32 {
        if a == b {
            return 0;
        }
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32
    }

    #[test]
    fn expm1_matches_libm() {
        let (mut worst, mut worst_x) = (0u32, 0.0f32);
        let mut check = |x: f32| {
            let got = expm1_nonpos(x);
            // Exact value rounded to f32, from f64.
            let want = (x as f64).exp_m1() as f32;
            let u = ulps(got, want);
            if u > worst {
                (worst, worst_x) = (u, x);
            }
            // libm's own expm1f is within 1 ulp of the same reference.
            assert!(ulps(libm::expm1f(x), want) <= 1, "libm at {x}");
        };
        // Every 37th f32 in [-20, 0): all exponents and mantissa patterns.
        let mut bits = 0x8000_0001u32;
        while f32::from_bits(bits) > -20.0 {
            check(f32::from_bits(bits));
            bits += 37;
        }
        for x in [
            0.0, -0.0, -1e-30, -1e-7, -0.3465, -0.3466, -1.0, -17.5, -17.6, -88.0, -1e30,
        ] {
            check(x);
        }
        assert_eq!(expm1_nonpos(f32::NEG_INFINITY), -1.0);
        assert_eq!(expm1_nonpos(0.0), 0.0);
        eprintln!("expm1_nonpos: max error {worst} ulp (at x = {worst_x:e})");
        assert!(worst <= 2, "{worst} ulp at {worst_x:e}");
    }

    #[test]
    fn elu_defined_everywhere() {
        assert_eq!(elu(2.5), 2.5);
        assert_eq!(elu(f32::INFINITY), f32::INFINITY);
        assert_eq!(elu(f32::NEG_INFINITY), -1.0);
        assert_eq!(elu(f32::NAN), 0.0);
        assert!((elu(-1.0) - (-0.632_120_56)).abs() < 1e-7);
    }
}
